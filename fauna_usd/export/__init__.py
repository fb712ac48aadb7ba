"""Hand-off of solved motion to DCC tools: UsdSkel (Blender, Maya, Houdini) and BVH."""
