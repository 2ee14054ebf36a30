"""The target: the bare-metal processor-in-the-loop program (hand-written C in this folder) and its build.

toolchain.py finds the cross compiler and the emulator, program.py builds the
target program and its host twins, replay.py runs records through them.
"""
