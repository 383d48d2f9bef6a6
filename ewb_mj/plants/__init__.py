"""The plants floor: the plant interface, the sensor model, divergence, the compiled
kernels that touch MuJoCo, and the multibody, batched and reduced plants.

Imports only the model floor.
"""
