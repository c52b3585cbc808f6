"""Importing stabjax changes no JAX global state; float64 is the caller's opt-in (``stabjax.configure``).

Each case runs in a fresh interpreter: this process is configured once by ``conftest.py``.
"""

import json
import os
import subprocess
import sys

import pytest

ENV = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "STABJAX_ENABLE_X64", "STABJAX_CPU_DEVICES")}


def _run(code: str) -> dict:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def plain_jax():
    return _run(
        "import json, jax\n"
        "print(json.dumps({'x64': jax.config.jax_enable_x64, 'cpu': jax.config.jax_num_cpu_devices,"
        " 'devices': len(jax.devices())}))"
    )


def test_import_changes_no_jax_flag(plain_jax):
    after = _run(
        "import json, jax\n"
        "before = [jax.config.jax_enable_x64, jax.config.jax_num_cpu_devices]\n"
        "import stabjax, stabjax.sweep, stabjax.cli\n"
        "after = [jax.config.jax_enable_x64, jax.config.jax_num_cpu_devices]\n"
        "print(json.dumps({'before': before, 'after': after, 'devices': len(jax.devices())}))"
    )
    assert after["before"] == after["after"] == [plain_jax["x64"], plain_jax["cpu"]]
    assert after["devices"] == plain_jax["devices"]
    assert plain_jax["x64"] is False  # else this test could not tell


def test_float64_without_configure_names_the_call():
    out = _run(
        "import json, numpy as np, stabjax\n"
        "from stabjax.config import configure_defaults, x64_enabled\n"
        "messages = []\n"
        "for call in (\n"
        "    lambda: stabjax.simulate(stabjax.systems.integrator(), stabjax.laws.integrator_power(-0.5, 1.0),"
        " np.array([[0.5]]), t1=1.0, steps=10),\n"
        "    lambda: stabjax.audit_law(stabjax.laws.integrator_power(-0.5, 1.0)),\n"
        "):\n"
        "    try:\n"
        "        call()\n"
        "    except ValueError as error:\n"
        "        messages.append(str(error))\n"
        "stabjax.configure(x64=False)\n"
        "configure_defaults()\n"  # a library user's own choice is kept
        "print(json.dumps({'messages': messages, 'kept': x64_enabled()}))"
    )
    assert len(out["messages"]) == 2
    for message in out["messages"]:
        assert "stabjax.configure(x64=True)" in message
        assert 'jax.config.update("jax_enable_x64", True)' in message
    assert "dtype='float64'" in out["messages"][0] and "dtype='float32'" in out["messages"][0]
    assert out["kept"] is False


def test_the_command_line_configures_itself(plain_jax):
    out = _run(
        "import json, jax\n"
        "from stabjax.cli import main\n"
        "main(['simulate', 'integrator_power', '--x0', '0.25', '--t1', '2', '--steps', '40'], standalone_mode=False)\n"
        "print(json.dumps({'x64': jax.config.jax_enable_x64, 'devices': len(jax.devices())}))"
    )
    assert out["x64"] is True
    assert out["devices"] == len(os.sched_getaffinity(0))
