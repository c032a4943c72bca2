"""The live viewer: pose → vertex arrays, a skinned character, cameras, GL rendering.

Everything that touches OpenGL (``renderer``, ``app``, ``headless``) imports
moderngl/glfw lazily so ``puppet check`` and the pure-numpy parts (geometry,
mesh, camera) work without a GL stack.
"""
