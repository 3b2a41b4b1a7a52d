"""C3RC Reflections add-on code: the bpy-free numeric core in ``core`` and the bpy glue beside it."""
