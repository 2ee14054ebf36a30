"""What a run writes, one module per format (each imported where it is used; nothing is imported here):

- ``npz``: a flight's log, streamed chunk by chunk (``record``, ``LogSpec``, ``write_npz``);
- ``ulog``: a flight as PX4's ULog topics in NED / FRD;
- ``rerun``: a scenario's flights as one Rerun recording (3D scene, time series, blueprint);
- ``plots``: the experiment figures (matplotlib, PNG);
- ``report``: the comparison table beside the paper's figures;
- ``jsonio``: JSON of results (numpy scalars, non-finite values as null, atomic).
"""
