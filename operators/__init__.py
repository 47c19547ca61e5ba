"""bpy side: export the scene and H = ∂/∂p, run the core, bring images back (DESIGN §9)."""
