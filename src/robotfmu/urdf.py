"""The public home of the URDF importer (``robotfmu.urdf.import_urdf``); the code lives in
:mod:`robotfmu.importers.urdf`."""

from robotfmu.importers.urdf import UrdfError, import_urdf, load_motor_table, write_urdf

__all__ = ["UrdfError", "import_urdf", "load_motor_table", "write_urdf"]
