"""bpy side: settings, panel and image datablocks (DESIGN §9)."""
