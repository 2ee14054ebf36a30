"""The commands of `mbd`, one module each: ``add(sub)`` makes its sub-parser (whose ``run`` default is
the command's ``run(args) -> exit code``); mbd.app.cli assembles them. Each module imports what its
command needs when it runs, so that `mbd --help` stays fast.
"""
