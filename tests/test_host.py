"""Host facts in records: what decides bits is recorded, and the key tells bit-compatible hosts apart."""
from __future__ import annotations

import json
import os
import subprocess
import sys

from benchmarks.host import BITS_FIELDS, bits_key, describe, host_facts, record_bits_key


def test_host_facts_name_the_cpu_the_kernels_and_the_versions():
    f = host_facts()
    assert set(BITS_FIELDS) <= set(f) and {"cpu_model", "bits_key"} <= set(f)
    assert f["aten_capability"] in ("DEFAULT", "AVX2", "AVX512", "ZVECTOR", "VSX", "SVE256")
    assert f["versions"]["torch"] and f["versions"]["pybullet"] and f["versions"]["numba"]
    assert json.loads(json.dumps(f)) == f  # plain JSON, as it goes into every record
    assert f["bits_key"] == bits_key(f) == record_bits_key({"host_facts": f}) and len(f["bits_key"]) == 12
    assert host_facts() == f  # stable within a process
    assert f["bits_key"] in describe(f) and f["cpu_vendor"] in describe(f)
    assert record_bits_key({"outcome": "success"}) is None and "unrecorded" in describe(None)


def test_the_key_follows_every_bit_deciding_fact_and_only_those():
    f = host_facts()
    for field, other in [("cpu_vendor", "SomeOtherVendor"), ("aten_capability", "OTHER"), ("torch_threads", 99),
                         ("numba_cpu", "generic-other"), ("versions", {**f["versions"], "torch": "0.0"})]:
        assert bits_key({**f, field: other}) != f["bits_key"], field
    assert bits_key({**f, "cpu_model": "another model name"}) == f["bits_key"]  # recorded, not in the key


def test_a_forced_instruction_set_is_seen_and_changes_the_key():
    code = "import json; from benchmarks.host import host_facts; print(json.dumps(host_facts()))"
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "default"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    forced = json.loads(out.strip().splitlines()[-1])
    assert forced["aten_capability"] == "DEFAULT" and forced["settings"]["ATEN_CPU_CAPABILITY"] == "default"
    here = host_facts()
    if here["aten_capability"] != "DEFAULT" or "ATEN_CPU_CAPABILITY" not in here["settings"]:
        assert forced["bits_key"] != bits_key({**here, "torch_threads": forced["torch_threads"]})
