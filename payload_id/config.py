"""ROS 2 params files (``node: ros__parameters: ...``) read without ROS.

The same files in ``msg_configs/`` configure the rclpy nodes (``--params-file``), the built-in DDS
runtime, offline replay and ``payload-id identify``. YAML is loaded with ``yaml.safe_load`` only.
"""
from __future__ import annotations

import fnmatch
import sys
from pathlib import Path
from typing import Any

import yaml

from payload_id.nodes.params import flatten

#: The shipped params files (installed to share/payload_id/msg_configs by colcon).
MSG_CONFIGS_DIR = Path(__file__).resolve().parent.parent / "msg_configs"


class ConfigError(ValueError):
    """A params file that cannot be used; the message names the file and the problem."""


def find_msg_config(name: str) -> Path:
    """Path of a shipped params file by file name (``paper_full_states.yaml``) or path."""
    path = Path(name)
    if path.exists():
        return path
    # the source tree, then the install prefix (colcon/pip data_files: share/payload_id/msg_configs)
    share = Path(sys.prefix) / "share" / "payload_id" / "msg_configs"
    candidates = [d / n for d in (MSG_CONFIGS_DIR, share) for n in (name, f"{name}.yaml")]
    for cand in candidates:
        if cand.exists():
            return cand
    raise ConfigError(f"params file {name!r} not found (looked in {MSG_CONFIGS_DIR})")


def _node_patterns(node_name: str, namespace: str) -> list[str]:
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    fq = f"{ns}/{node_name}"
    return [fq, fq.lstrip("/"), node_name]


def load_params_file(path: str | Path, node_name: str, namespace: str = "") -> dict[str, Any]:
    """Flat dotted parameters for ``node_name`` from a ROS 2 params file.

    Entries whose key matches the node (``/**``, ``/ns/*``, ``node_name``, ``/ns/node_name``) are
    merged in file order, as rcl does. Raises :class:`ConfigError` on unreadable or malformed files.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"cannot read params file {path}: {exc}") from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"params file {path} is not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise ConfigError(f"params file {path}: expected a mapping of node names at the top level")
    fq_names = _node_patterns(node_name, namespace)
    out: dict[str, Any] = {}
    for key, body in doc.items():
        key = str(key)
        if not any(fnmatch.fnmatchcase(name, key.replace("/**", "*") if key != "/**" else "*")
                   or fnmatch.fnmatchcase(name, key) for name in fq_names):
            continue
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ConfigError(f"params file {path}: entry {key!r} has no 'ros__parameters' mapping")
        params = body["ros__parameters"]
        if params is None:
            continue
        if not isinstance(params, dict):
            raise ConfigError(f"params file {path}: {key}.ros__parameters must be a mapping")
        out.update(flatten(params))
    return out


def has_section(path: str | Path, node_name: str, namespace: str = "") -> bool:
    """True if the params file has an entry for ``node_name`` itself (not only ``/**``)."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return False
    if not isinstance(doc, dict):
        return False
    names = _node_patterns(node_name, namespace)
    return any(str(k) not in ("/**", "**", "*", "/*") and
               any(fnmatch.fnmatchcase(n, str(k)) for n in names) for k in doc)


def check_sensor_consistency(simulator: dict[str, Any], identifier: dict[str, Any]) -> None:
    """Raise :class:`ParameterError` naming the first ``sensors.*`` parameter on which the
    simulator's and the identifier's parameters (flat, from the same params files) disagree:
    the identifier must be configured with the sensors the simulator publishes."""
    sim = resolve(SENSOR_PARAMETERS, {k: v for k, v in simulator.items()
                                      if k.startswith("sensors.")})
    ide = resolve(SENSOR_PARAMETERS, {k: v for k, v in identifier.items()
                                      if k.startswith("sensors.")})
    for spec in SENSOR_PARAMETERS:
        a, b = list(sim[spec.name]), list(ide[spec.name])
        if a != b:
            raise ParameterError(spec.name, f"the params file gives the simulator {a} and the "
                                            f"identifier {b}: the identifier must be configured "
                                            "with the sensors the simulator publishes")


# --- parameter declarations shared by the nodes, `payload-id identify` and replay ----------------
from payload_id.identification.pipeline import METHODS, IdentifierConfig  # noqa: E402
from payload_id.model.parameters import PlantParameters, ParameterRangeError  # noqa: E402
from payload_id.model.sensors import KINDS, SensorConfigError, SensorSet  # noqa: E402
from payload_id.nodes.params import ParameterError, ParameterSpec, resolve  # noqa: E402

_P = PlantParameters()

PLANT_PARAMETERS = [
    ParameterSpec("plant.length", _P.length, "link length L [m]", 1e-3, 1e3),
    ParameterSpec("plant.density", _P.density, "link linear density rho [kg/m]", 1e-6, 1e6),
    ParameterSpec("plant.youngs_modulus", _P.youngs_modulus, "Young's modulus E [Pa]", 1.0, 1e13),
    ParameterSpec("plant.area_moment", _P.area_moment, "second moment of area I [m^4]", 1e-16, 1.0),
    ParameterSpec("plant.thickness", _P.thickness, "section height h [m] (strain = -(h/2) w'')",
                  1e-6, 10.0),
    ParameterSpec("plant.n_modes", _P.n_modes, "number of assumed cantilever modes", 1, 30),
    ParameterSpec("plant.damping_ratio", _P.damping_ratio,
                  "modal damping ratio of every flexible mode [-]", 0.0, 1.0),
    ParameterSpec("plant.working_point", _P.working_point,
                  "joint angle theta0 of the linearization [rad]", -6.3, 6.3),
    ParameterSpec("plant.coefficients", _P.coefficients,
                  "assumed-modes coefficients: exact (from the mode shapes) or paper (printed)",
                  choices=("exact", "paper")),
]
PAYLOAD_PARAMETERS = [
    ParameterSpec("payload.mass", _P.payload_mass, "payload mass m_e [kg]", 0.0, 1e7),
    ParameterSpec("payload.inertia", _P.payload_inertia,
                  "payload moment of inertia J_e about its centre of mass [kg m^2]", 0.0, 1e8),
]
SENSOR_PARAMETERS = [
    ParameterSpec("sensors.names", ["theta", "eta_1", "eta_2", "theta_dot", "eta_1_dot",
                                    "eta_2_dot"], "output channel names (unique)"),
    ParameterSpec("sensors.kinds", ["encoder", "modal_displacement", "modal_displacement", "gyro",
                                    "modal_velocity", "modal_velocity"],
                  "kind of each channel: " + ", ".join(KINDS)),
    ParameterSpec("sensors.positions", [0.0] * 6,
                  "position x [m] along the link of each channel (strain, deflection, "
                  "acceleration; 0 otherwise)", list_type=float),
    ParameterSpec("sensors.modes", [0, 1, 2, 0, 1, 2],
                  "mode number of each modal channel (0 otherwise)", list_type=int),
]
IDENTIFICATION_PARAMETERS = [
    ParameterSpec("identification.method", "paper", "identification method",
                  choices=METHODS),
    ParameterSpec("identification.observer_order", 0,
                  "OKID observer order p (0 = smallest p with p m >= 2N)", 0, 500),
    ParameterSpec("identification.era_alpha", 40, "ERA Hankel block rows alpha", 1, 1000),
    ParameterSpec("identification.era_beta", 40, "ERA Hankel block columns beta", 1, 1000),
    ParameterSpec("identification.order", 0,
                  "ERA model order (0 = 2N when the singular values support it)", 0, 1000),
    ParameterSpec("identification.rigid_frequency", 2.0,
                  "modes below this frequency [rad/s] are the rigid rotation", 0.0, 1e4),
    ParameterSpec("identification.max_relative_sd", 0.05,
                  "relative SD above which an estimate is WARN", 0.0, 10.0),
    ParameterSpec("identification.max_frequency_mismatch", 1e-3,
                  "frequency mismatch of the estimated model above which an estimate is WARN",
                  0.0, 1.0),
]
TIME_PARAMETERS = [
    ParameterSpec("sample_rate", 1000.0, "sample rate [Hz]", 1.0, 1e5),
]


def _plant_kwargs(params: dict[str, Any]) -> dict[str, Any]:
    return {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("plant.")}


def plant_from_params(params: dict[str, Any], with_payload: bool = True) -> PlantParameters:
    """PlantParameters from resolved flat parameters; errors name the ROS parameter."""
    kw = _plant_kwargs(params)
    if with_payload and "payload.mass" in params:
        kw["payload_mass"] = params["payload.mass"]
        kw["payload_inertia"] = params["payload.inertia"]
    try:
        return PlantParameters(**kw)
    except ParameterRangeError as exc:
        name = {"payload_mass": "payload.mass", "payload_inertia": "payload.inertia"}.get(
            exc.field, f"plant.{exc.field}")
        raise ParameterError(name, str(exc)) from exc


def sensors_from_params(params: dict[str, Any], plant: PlantParameters) -> SensorSet:
    from payload_id.model.manipulator import ManipulatorModel

    try:
        sensors = SensorSet.from_params(params)
        sensors.validate_for(ManipulatorModel(plant))
    except SensorConfigError as exc:
        raise ParameterError(exc.parameter, str(exc)) from exc
    return sensors


def identifier_config_from_params(params: dict[str, Any]) -> IdentifierConfig:
    """IdentifierConfig from resolved flat parameters (plant.*, sensors.*, identification.*)."""
    plant = plant_from_params(params, with_payload=False)
    sensors = sensors_from_params(params, plant)
    g = lambda k: params[f"identification.{k}"]  # noqa: E731
    try:
        return IdentifierConfig(
            plant=plant, sensors=sensors, method=g("method"),
            observer_order=g("observer_order") or None, era_alpha=g("era_alpha"),
            era_beta=g("era_beta"), order=g("order") or None,
            rigid_frequency=g("rigid_frequency"), max_relative_sd=g("max_relative_sd"),
            max_frequency_mismatch=g("max_frequency_mismatch"))
    except ValueError as exc:
        raise ParameterError("identification", str(exc)) from exc


def load_identifier_config(path: str | Path | None, node_name: str = "identifier",
                           overrides: dict[str, Any] | None = None) -> IdentifierConfig:
    """IdentifierConfig from a ROS 2 params file (``/**`` and ``identifier`` sections)."""
    raw = load_params_file(find_msg_config(str(path)), node_name) if path else {}
    raw.update(overrides or {})
    specs = PLANT_PARAMETERS + SENSOR_PARAMETERS + IDENTIFICATION_PARAMETERS + TIME_PARAMETERS
    known = {s.name for s in specs}
    resolved = resolve(specs, {k: v for k, v in raw.items() if k in known})
    return identifier_config_from_params(resolved)
