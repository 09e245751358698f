"""Named values of integer variables: an FMU may name the values of an Int32 / Integer variable
(``method``: 0 ``tustin`` ... 3 ``matched``) in an annotation of the variable in its
modelDescription.xml -- FMI 3.0 ``<Annotations><Annotation type="org.robotfmu.items">``, FMI 2.0
``<Annotations><Tool name="org.robotfmu.items">``, each holding
``<Items><Item name="backward" value="2"/>...</Items>`` (written by robotfmu's builder).

Other importers ignore the annotation and take the numbers; robotfmu's master and SSP export
also take the names.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from typing import Any
from xml.etree import ElementTree

__all__ = ["ITEMS_ANNOTATION", "read_value_names", "value_names_from_xml", "named_value"]

ITEMS_ANNOTATION = "org.robotfmu.items"


def read_value_names(path: str | os.PathLike) -> dict[str, dict[str, int]]:
    """Variable name -> {value name: value} for every variable of the FMU (a .fmu file or an
    extracted directory) that names its values."""
    path = os.fspath(path)
    if os.path.isdir(path):
        with open(os.path.join(path, "modelDescription.xml"), "rb") as f:
            xml = f.read()
    else:
        with zipfile.ZipFile(path) as z:
            xml = z.read("modelDescription.xml")
    return value_names_from_xml(ElementTree.fromstring(xml))


def value_names_from_xml(root: Any) -> dict[str, dict[str, int]]:
    """:func:`read_value_names` of the parsed modelDescription.xml ``root`` (an ElementTree or
    lxml element; lxml's comments are skipped)."""
    out: dict[str, dict[str, int]] = {}
    for var in root.iter():
        if not isinstance(var.tag, str):
            continue
        for child in var:  # var/Annotations/* (children only: a tenth of findall's time)
            if child.tag != "Annotations" or not var.get("name"):
                continue
            for box in child:
                if not isinstance(box.tag, str):
                    continue
                if ITEMS_ANNOTATION in (box.get("type"), box.get("name")):
                    out[var.get("name", "")] = {
                        i.get("name", ""): int(i.get("value", "0")) for i in box.iter("Item")
                    }
    return out


def named_value(value: str, names: Mapping[str, int], where: str, error=ValueError) -> int:
    """The number of the value named ``value`` (a decimal string is taken as the number), else
    ``error`` naming ``where``, the value and the choices."""
    if value in names:
        return names[value]
    try:
        return int(value)
    except ValueError:
        choices = ", ".join(f"{k!r} ({v})" for k, v in names.items())
        raise error(f"{where} = {value!r}: expected an integer or one of {choices}") from None
