"""FMI 2.0 / 3.0 Co-Simulation FMUs and the SSP of the closed loop, from a generated tree."""
