"""The ROS-free core never imports rclpy (checked in a fresh interpreter)."""

import subprocess
import sys

CORE = ['codec', 'conversions', 'mux', 'odometry', 'link', 'controller', 'params']


def test_core_modules_do_not_import_rclpy():
    imports = '; '.join(f'import atrv_base_bridge.{m}' for m in CORE)
    code = f"{imports}; import sys; print(sorted(m for m in sys.modules if 'rclpy' in m))"
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60, check=True)
    assert out.stdout.strip() == '[]', out.stdout
