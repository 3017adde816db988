"""The robot-side modules run on a Pi Zero with only the `pi` extra: no numba, dask, matplotlib."""

import subprocess
import sys
import textwrap

PI_MODULES = [
    "kobot.controller.comms",
    "kobot.controller.config",
    "kobot.controller.landmarks",
    "kobot.controller.odometry",
    "kobot.controller.peripherals",
    "kobot.controller.persistence",
    "kobot.controller.qtable_wire",
    "kobot.controller.supervised_controller",
    "kobot.controller.supervision",
    "kobot.controller.supervision_wire",
]


def test_robot_side_modules_import_without_the_sim_extra():
    code = textwrap.dedent(f"""
        import importlib, sys

        class NotOnAPi:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("numba", "dask", "matplotlib"):
                    raise ImportError(name + " is not installed on a robot")
                return None

        sys.meta_path.insert(0, NotOnAPi())
        for module in {PI_MODULES!r}:
            importlib.import_module(module)
        # Q-table sharing merges with the behaviour's rule, imported when first needed.
        import numpy as np
        from kobot.controller.comms import QTableReceiver
        from kobot.controller.qtable_wire import encode_message
        key = bytes(range(32))
        rx = QTableReceiver(key, own_robot_id=1, expected_shape=(2, 2))
        rx.accept(encode_message(key, 2, 1, np.ones((2, 2)), waiting=True, partner_id=1))
        assert rx.merge_partner_into(np.zeros((2, 2)), 2) == 4
    """)
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=False, timeout=60)
    assert result.returncode == 0, result.stderr
