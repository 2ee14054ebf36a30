"""The Jinja templates of every generated file, the static FMI shell, and the skeleton `mbd init` writes
(package data of the toolchain, read through importlib.resources: mbd.core.paths.templates)."""
