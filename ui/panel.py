"""The first panel: 3D Viewport sidebar, tab "Path Warp" — settings and the button (issue 3 §6)."""
import bpy


class VIEW3D_PT_path_warp(bpy.types.Panel):
    bl_label = "Path Warp Gradient"
    bl_idname = "VIEW3D_PT_path_warp"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Path Warp"

    def draw(self, context):
        s = context.scene.path_warp
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column()
        col.prop(s, "parameter")
        if s.parameter == "PROPERTY":
            col.prop(s, "target")
            col.prop(s, "data_path")
            col.prop(s, "array_index")
        col.prop(s, "p0")
        col.prop(s, "fd_step")
        col.prop(s, "velocity_step")
        col = layout.column()
        col.prop(s, "spp")
        col.prop(s, "max_bounces")
        col.prop(s, "seed")
        col.prop(s, "threads")
        layout.label(text="Estimators")
        layout.prop(s, "estimators", expand=True)
        layout.prop(s, "output_dir")
        layout.operator("pathwarp.compute_gradient", icon="RENDER_STILL")
        if s.last_report:
            box = layout.box()
            for line in s.last_report.splitlines()[:12]:
                box.label(text=line)


def register():
    bpy.utils.register_class(VIEW3D_PT_path_warp)


def unregister():
    bpy.utils.unregister_class(VIEW3D_PT_path_warp)
