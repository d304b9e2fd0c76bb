"""Pictures of the world: figures (matplotlib), videos (NumPy frames, ffmpeg), env rendering.

Everything here draws; nothing simulates. It sits above the world and below the environments,
whose ``render()`` uses :mod:`crestrl.drawing.render`.
"""
