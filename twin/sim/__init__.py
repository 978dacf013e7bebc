"""MuJoCo side of the twin: model loading and composition, named index arrays, and the
binding of the simulated mechanisms to the frames of ``twin.kinematics``; the operator and
the gravity models as compiled kernels."""

from .gravity import MasterGravity, SlaveGravity, master_gravity, slave_gravity
from .master import MasterSim, loop_holding_torques, site_pose
from .models import MODELS_DIR, ModelError, element_id, load_model, model_path
from .operator import Grip, Operator, operator_apply
from .scene import Scene, TableSpec, compile_scene, scene_xml
from .slave import SlaveSim

__all__ = [
    "Grip", "MODELS_DIR", "MasterGravity", "MasterSim", "ModelError", "Operator", "Scene",
    "SlaveGravity", "SlaveSim", "TableSpec", "compile_scene", "element_id", "load_model",
    "loop_holding_torques", "master_gravity", "model_path", "operator_apply", "scene_xml",
    "site_pose", "slave_gravity",
]
