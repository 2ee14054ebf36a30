"""The documentation's generated parts: references written from the code (``make docs-ref`` writes
docs/reference/, a test fails when the committed pages differ) and the results pages rendered at
``make docs`` time from whatever results exist (mkdocs hook, mbd.app.docs.hooks).

- params.py: every parameter of the vehicle, the nominal model and every registered law's blocks;
- cli.py: every command and option of ``mbd``, from its parser;
- formats.py: every key of the scenario and campaign files, from their validators' tables;
- schema.py: the JSON schema of ``generated/description.json``, from the description's dataclasses;
- tests.py: what each test module proves, from its docstring;
- results.py: the results and speed tables from results/*.json (never typed);
- write.py: writes (or checks) the reference pages.
"""
