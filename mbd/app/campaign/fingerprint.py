"""What a campaign's rows depend on besides its content: the generated models and the code.

The models are named by the description of the generated tree (``generated/description.json``,
checked against its hash): per scenario and controller the model hashes of the controller and the
plant that fly it (the hashes their generated headers state), with the switch set when the campaign
flies another than the generated one. The code is the sources that turn values into rows (the
simulator, the laws and the framework under them) and the versions of the libraries that draw the
noise and the design. Nothing is emitted or compiled to compute it.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Mapping

import numpy as np

import mbd.core
import mbd.models
import mbd.sim
from mbd.codegen.generate import committed
from mbd.core import paths
from mbd.models.parameters import space
from mbd.sim.campaign import Campaign


def model_hashes(c: Campaign) -> dict[str, str]:
    """``scenario/controller`` -> the generated controller's and plant's model hashes (and the switch set
    when the campaign's is not the generated one)."""
    desc = committed().desc
    plant = desc.plant(c.plant).model_hash[:16]
    out = {}
    for ctrl in c.controllers:
        table = space(ctrl).table
        switches = {k: int(v) for k, v in c.values[ctrl].items() if k in table and table[k].kind == "switch"}
        generated = desc.controller_with(ctrl, switches)
        if generated is not None:
            name = f"{generated.model_hash[:16]}+{plant}"
        else:     # the law's sources are in code_hash; the switches fold them into this model
            tag = hashlib.sha256(json.dumps(sorted(switches.items())).encode()).hexdigest()[:8]
            name = f"{desc.controller(ctrl).model_hash[:16]}/s{tag}+{plant}"
        for sc in c.scenarios:
            out[f"{sc.name}/{ctrl}"] = name
    return out


def code_hash() -> str:
    """Hash of the sources that turn values into rows (mbd.sim, mbd.models, mbd.core, the project's law
    files) and the versions of the libraries that draw the noise and the design or build the rollout."""
    import casadi
    import scipy
    h = hashlib.sha256()
    for pkg in (mbd.core, mbd.models, mbd.sim):
        folder = Path(pkg.__file__).parent
        for path in sorted(folder.rglob("*.py")):
            h.update(str(path.relative_to(folder)).encode() + b"\0" + path.read_bytes())
    for entry in paths.project().models:
        if entry.endswith(".py"):
            h.update(Path(entry).name.encode() + b"\0" + Path(entry).read_bytes())
    h.update(f"{np.__version__} {scipy.__version__} {casadi.__version__}".encode())
    return h.hexdigest()[:16]


def fingerprint(c: Campaign) -> dict:
    """What the rows of this campaign depend on besides its content: the description, the models, the code."""
    return {"description": committed().desc.hash[:16], "models": model_hashes(c), "code": code_hash()}


def campaign_key(c: Campaign, fp: Mapping) -> str:
    text = json.dumps({"content": c.content(), "fingerprint": fp}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]
