"""The robot: parameters, the equations in both forms, their linearisation."""
