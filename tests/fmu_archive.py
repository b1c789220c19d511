"""Altered copies of an FMU archive, for the tests of how bad FMUs are refused."""

import zipfile


def copy_fmu(source, target, rename=lambda name: name, edit_description=lambda xml: xml):
    """Copy ``source`` to ``target``, renaming entries and editing modelDescription.xml (bytes)."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            data = src.read(info.filename)
            if info.filename == "modelDescription.xml":
                data = edit_description(data)
            dst.writestr(rename(info.filename), data)
    return target
