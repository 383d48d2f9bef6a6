"""The loop floor: scenarios, faults, demand profiles, the runner (the Python loop, the
test oracle) and the compiled loop's driver.

Imports the model, plants and controllers floors.
"""
