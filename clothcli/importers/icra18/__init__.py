"""Import the public dataset of Yuan et al., ICRA 2018 (`Data_ICRA18.tar`): `clothcli data import-icra18`.

labels: the explicit label / textile mapping; source: folder or tar index; metadata: the JSON files;
kinect: one Kinect npz in metres and the world frame; trial: one trial → IterationRecord; importer: the run.
"""

from clothcli.importers.icra18.importer import Icra18Importer, ImportReport, session_id_for

__all__ = ["Icra18Importer", "ImportReport", "session_id_for"]
