"""The public API: everything re-exported from oft_control is documented; the core stays light."""

import inspect
import subprocess
import sys

import oft_control


def test_every_public_name_has_a_docstring():
    """Each name in oft_control.__all__ (and each public method of its classes) has a docstring."""
    missing = []
    for name in oft_control.__all__:
        obj = getattr(oft_control, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            if not inspect.getdoc(obj):
                missing.append(name)
            if inspect.isclass(obj):
                for meth_name, meth in vars(obj).items():
                    if not meth_name.startswith("_") and callable(meth) and not inspect.getdoc(
                            getattr(obj, meth_name)):
                        missing.append(f"{name}.{meth_name}")
    assert missing == []


def test_core_import_does_not_load_presentation_libraries():
    """`import oft_control` imports neither matplotlib nor meshcat (they are loaded lazily)."""
    code = ("import sys, oft_control; "
            "print(sorted(m for m in ('matplotlib', 'meshcat') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
