"""Test-wide settings: Lab Streaming Layer stays on this machine (``tests/data/lsl_api.cfg``:
``ResolveScope = machine``, IPv6 off), set before liblsl is loaded by any test."""

import os
from pathlib import Path

os.environ["LSLAPICFG"] = str(Path(__file__).parent / "data" / "lsl_api.cfg")
