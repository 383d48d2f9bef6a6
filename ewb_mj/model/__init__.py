"""The model floor: the parameter set, the geometry, the MJCF and the meshes built from
it, and the reduced model's equations (the paper's fifth-order state-space model).

Imports nothing above it (the floors: model <- plants <- controllers <- loop <-
studies, viz <- cli).
"""
