"""Path Warp Gradient core: numpy + embreex only, never imports bpy (DESIGN §9)."""
