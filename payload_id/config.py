"""ROS 2 params files (``node: ros__parameters: ...``) and ``-p`` overrides, read without ROS,
with rcl's rules (rcl_yaml_param_parser and rclpy's ``Node.get_parameters``, ROS 2 Humble).

The same files in ``msg_configs/`` configure the rclpy nodes (``--params-file``), the built-in DDS
runtime, offline replay and ``payload-id identify``; all of them resolve parameters here, so a
file means the same everywhere:

- **One store, in command-line order.** ``--params-file`` and ``-p`` write into one ordered list
  of node-name entries. An entry is created where its name first appears; a later write to the
  same name (the same string) updates it in place. ``-p name:=value`` writes to the entry
  ``/**``, ``-p node:name:=value`` to the entry ``node``.
- **Node names.** Nested keys above ``ros__parameters`` are joined with ``/``
  (``arm1: {identifier: ...}`` is the entry ``arm1/identifier``).
- **Matching.** An entry applies to a node when its name, with a leading ``/``, matches the
  node's fully qualified name with ``/*`` read as one namespace or name token and ``/**`` as
  any number of them: ``/**`` matches every node, ``/**/identifier`` an ``identifier`` in any
  namespace, while ``identifier`` matches ``/identifier`` only (not ``/arm1/identifier``).
- **Precedence.** The matching entries are applied in the order they were created, so a later
  entry wins. A plain ``-p`` writes into ``/**``: when a params file with a ``/**`` section (as
  every shipped one) or an earlier ``-p`` created that entry first, the file's node sections,
  created after it, beat the ``-p`` whatever its position on the command line; after a file
  without a ``/**`` section the ``-p`` creates ``/**`` last and wins. ``-p node:name:=value``
  beats the file when the entry ``node`` is new, i.e. after the file's sections (rclcpp issue
  953 describes this rule).
- **Values.** An unquoted scalar is a bool (``true``/``yes``/``on``/``y`` ... in rcl's
  spellings), else an integer if C ``strtoll(s, 0)`` reads all of it (``010`` is 8, ``0x10``
  16), else a double if ``strtod`` reads all of it (``1e-3``, ``inf``, ``.nan``), else a string;
  a quoted scalar is a string. Arrays hold one type; aliases are refused.
"""
from __future__ import annotations

import math
import re
import sys
from pathlib import Path
from typing import Any

import yaml

#: The shipped params files (installed to share/payload_id/msg_configs by colcon).
MSG_CONFIGS_DIR = Path(__file__).resolve().parent.parent / "msg_configs"
#: rcl's key of a node's parameters in a params file
PARAMS_KEY = "ros__parameters"
#: the params file every command and node uses when none is given (the paper's full-state set)
DEFAULT_MSG_CONFIG = "paper_full_states.yaml"


class ConfigError(ValueError):
    """A params file that cannot be used; the message names the file and the problem."""


def _installed_msg_configs(module_file: str = __file__) -> list[Path]:
    """share/payload_id/msg_configs of the installation: the colcon install space (found by
    ament_index on a sourced ROS 2 system; else relative to this file, whose install path is
    <prefix>/lib/pythonX.Y/site-packages/payload_id/config.py) and pip's data_files prefix."""
    out = []
    try:
        from ament_index_python.packages import get_package_share_directory

        out.append(Path(get_package_share_directory("payload_id")) / "msg_configs")
    except Exception:  # noqa: BLE001 - not a ROS 2 installation, or the package is not indexed
        pass
    here = Path(module_file).resolve()
    if len(here.parents) > 4:
        out.append(here.parents[4] / "share" / "payload_id" / "msg_configs")
    out.append(Path(sys.prefix) / "share" / "payload_id" / "msg_configs")
    return out


def find_msg_config(name: str) -> Path:
    """Path of a shipped params file by file name (``paper_full_states.yaml``) or path."""
    path = Path(name)
    if path.exists():
        return path
    dirs = [MSG_CONFIGS_DIR, *_installed_msg_configs()]
    for d in dirs:
        for cand in (d / name, d / f"{name}.yaml"):
            if cand.exists():
                return cand
    found = [d for d in dict.fromkeys(dirs) if d.is_dir()]
    shipped = sorted({f.name for d in found for f in d.glob("*.yaml")})
    raise ConfigError(f"params file {name!r} not found: no such file in the current directory "
                      f"({Path.cwd()}), nor a shipped one of that name in "
                      + (", ".join(str(d) for d in found) or "any msg_configs directory")
                      + (f" (shipped: {', '.join(shipped)})" if shipped else ""))


# --- rcl's value typing ---------------------------------------------------------------------
_BOOL_TRUE = ("Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON")
_BOOL_FALSE = ("N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF")
_YAML_SPECIAL_FLOAT = {f"{sign}.{word}": -math.inf if sign == "-" else math.inf
                       for sign in ("", "+", "-") for word in ("inf", "Inf", "INF")}
_YAML_SPECIAL_FLOAT.update({f".{word}": math.nan for word in ("nan", "NaN", "NAN")})
_C_INT = re.compile(r"[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)\Z")
_C_DEC_FLOAT = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?\Z")
_C_HEX_FLOAT = re.compile(r"[+-]?0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)"
                          r"([pP][+-]?[0-9]+)?\Z")
_C_INF_NAN = re.compile(r"[+-]?(inf|infinity|nan(\([0-9A-Za-z_]*\))?)\Z", re.IGNORECASE)


def rcl_scalar(text: str, quoted: bool = False) -> bool | int | float | str:
    """A params-file or ``-p`` scalar typed as rcl types it (``get_value`` in
    rcl_yaml_param_parser): quoted -> string; else bool, int64 (all of it read by
    ``strtoll(text, 0)``, in range), double (all of it read by ``strtod``, no overflow), or
    the string itself."""
    if quoted:
        return text
    if text in _BOOL_TRUE:
        return True
    if text in _BOOL_FALSE:
        return False
    if _C_INT.match(text):
        body = text.lstrip("+-")
        sign = -1 if text.startswith("-") else 1
        base = 16 if body[:2] in ("0x", "0X") else 8 if body.startswith("0") and body != "0" \
            else 10
        value = sign * int(body, base)
        if -2**63 <= value < 2**63:
            return value
    if text in _YAML_SPECIAL_FLOAT:
        return _YAML_SPECIAL_FLOAT[text]
    if _C_INF_NAN.match(text):
        return float(text.split("(")[0])
    if _C_DEC_FLOAT.match(text):
        value = float(text)
    elif _C_HEX_FLOAT.match(text):
        try:
            value = float.fromhex(text if "p" in text.lower() else text + "p0")
        except OverflowError:  # strtod: ERANGE
            return text
    else:
        return text
    # strtod sets ERANGE on overflow and on underflow (below the smallest normal double): rcl
    # keeps the text as a string then
    mantissa = re.split(r"[pP]" if _C_HEX_FLOAT.match(text) else r"[eE]", text)[0]
    nonzero = re.search(r"[1-9a-fA-F]" if _C_HEX_FLOAT.match(text) else r"[1-9]",
                        mantissa.lstrip("+-").removeprefix("0x").removeprefix("0X"))
    if math.isinf(value) or (nonzero and abs(value) < sys.float_info.min):
        return text
    return value


class ParameterValueError(ValueError):
    """A parameter value rcl would refuse; the message says which and why."""


def rcl_value(node: yaml.Node, where: str) -> Any:
    """The value of a composed YAML node: a scalar (:func:`rcl_scalar`) or a list of scalars of
    one type (rcl's arrays: bool, int64, double or string)."""
    if isinstance(node, yaml.ScalarNode):
        quoted = node.style in ("'", '"')
        if not quoted and node.value == "":
            raise ParameterValueError(f"{where}: no value (rcl refuses an empty value; write "
                                      "'' for an empty string)")
        return rcl_scalar(node.value, quoted)
    if isinstance(node, yaml.SequenceNode):
        items = []
        for item in node.value:
            if not isinstance(item, yaml.ScalarNode):
                raise ParameterValueError(f"{where}: arrays hold scalars only (bool, int, "
                                          "float or string), not nested arrays or mappings")
            items.append(rcl_value(item, where))
        kinds = {type(v) for v in items}
        if len(kinds) > 1:
            raise ParameterValueError(
                f"{where}: arrays must hold values of one type (bool, int, float or string), "
                f"got {sorted(k.__name__ for k in kinds)} (rcl: a float array needs a decimal "
                "point in every element)")
        return items
    raise ParameterValueError(f"{where}: a parameter value cannot be a mapping")


def compose_yaml(text: str, where: str) -> yaml.Node | None:
    """The YAML node tree of ``text`` (duplicate keys kept, as rcl's event parser keeps them);
    aliases are refused as rcl refuses them."""
    try:
        if any(isinstance(ev, yaml.AliasEvent) for ev in yaml.parse(text, Loader=yaml.SafeLoader)):
            raise ParameterValueError(f"{where}: YAML aliases (*name) are not supported by rcl")
        return yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        raise ParameterValueError(f"{where}: not valid YAML ({exc})") from exc


# --- rcl's parameter store and rclpy's node matching ------------------------------------------
_NAME_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def fully_qualified_name(node_name: str, namespace: str = "") -> str:
    """``/ns/node`` (``/node`` in the root namespace)."""
    ns = namespace.strip("/")
    return f"/{ns}/{node_name}" if ns else f"/{node_name}"


def node_name_matches(entry: str, fqn: str) -> bool:
    """Whether the store entry ``entry`` applies to the node ``fqn`` (rclpy: a leading ``/``
    added, ``/*`` replaced by one ``(/token)``, a full regular-expression match)."""
    name = entry if entry.startswith("/") else "/" + entry
    try:  # entry names are validated tokens, '/' and '*': nothing else to escape
        return re.fullmatch(name.replace("/*", r"(/\w+)"), fqn, flags=re.ASCII) is not None
    except re.error:
        return False


def _check_entry_name(name: str, where: str) -> None:
    """rcl's ``_validate_name``: namespace tokens and the node name are ROS names, or the
    wildcards ``*`` / ``**``."""
    if name in ("/**", "/*"):
        return
    tokens = name[1:].split("/") if name.startswith("/") else name.split("/")
    for k, token in enumerate(tokens):
        if token == "":
            raise ConfigError(f"{where}: node name {name!r} has an empty token (repeated or "
                              "trailing '/')")
        if token in ("*", "**") or _NAME_TOKEN.match(token):
            continue
        what = "node name" if k == len(tokens) - 1 else "namespace token"
        raise ConfigError(f"{where}: invalid {what} {token!r} in {name!r} (letters, digits "
                          "and '_', not starting with a digit; or the wildcards * and **)")


class ParameterStore:
    """rcl's ``rcl_params_t``: node-name entries in creation order, each {dotted name: value}.

    :meth:`read_file` (``--params-file``) and :meth:`set` (``-p``) write into it in command-line
    order; :meth:`for_node` gives what one node gets, as rclpy's ``Node.get_parameters``."""

    def __init__(self) -> None:
        self.entries: dict[str, dict[str, Any]] = {}

    def set(self, entry: str, name: str, value: Any) -> None:
        self.entries.setdefault(entry, {})[name] = value

    def read_file(self, path: str | Path) -> None:
        """Add a params file's entries (rcl's ``rcl_parse_yaml_file``); :class:`ConfigError`
        names the file and what is wrong."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ConfigError(f"cannot read params file {path}: {exc}") from exc
        try:
            root = compose_yaml(text, f"params file {path}")
        except ParameterValueError as exc:
            raise ConfigError(str(exc)) from exc
        if root is None:
            return
        if not isinstance(root, yaml.MappingNode):
            raise ConfigError(f"params file {path}: expected a mapping of node names at the "
                              "top level")
        self._node_level(root, "", path)

    def _node_level(self, node: yaml.MappingNode, prefix: str, path: Path) -> None:
        for key_node, body in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.value == "":
                raise ConfigError(f"params file {path}, line {key_node.start_mark.line + 1}: "
                                  "expected a node name")
            key = key_node.value
            line = key_node.start_mark.line + 1
            if key == PARAMS_KEY:
                if not prefix:
                    raise ConfigError(f"params file {path}, line {line}: no node name before "
                                      f"{PARAMS_KEY}")
                _check_entry_name(prefix, f"params file {path}, line {line}")
                entry = self.entries.setdefault(prefix, {})
                if isinstance(body, yaml.ScalarNode) and body.value in ("", "~", "null") \
                        and body.style is None:
                    continue  # an empty section
                if not isinstance(body, yaml.MappingNode):
                    raise ConfigError(f"params file {path}: {prefix}.{PARAMS_KEY} (line {line}) "
                                      "must be a mapping of parameter names")
                self._param_level(body, "", entry, path, prefix)
                continue
            name = key if not prefix else prefix + key if prefix.endswith("/") \
                else f"{prefix}/{key}"
            if not isinstance(body, yaml.MappingNode):
                raise ConfigError(f"params file {path}, line {line}: entry {name!r} has no "
                                  f"{PARAMS_KEY!r} mapping (a value before {PARAMS_KEY})")
            self._node_level(body, name, path)

    def _param_level(self, node: yaml.MappingNode, prefix: str, entry: dict[str, Any],
                     path: Path, node_name: str) -> None:
        for key_node, body in node.value:
            if not isinstance(key_node, yaml.ScalarNode) or key_node.value == "":
                raise ConfigError(f"params file {path}, line {key_node.start_mark.line + 1}: "
                                  "expected a parameter name")
            name = f"{prefix}.{key_node.value}" if prefix else key_node.value
            if isinstance(body, yaml.MappingNode):
                self._param_level(body, name, entry, path, node_name)
                continue
            where = f"params file {path}, line {key_node.start_mark.line + 1}, {node_name}: {name}"
            try:
                entry[name] = rcl_value(body, where)
            except ParameterValueError as exc:
                raise ConfigError(str(exc)) from exc

    def for_node(self, node_name: str, namespace: str = "") -> dict[str, Any]:
        """The flat parameters of the node ``namespace/node_name``: every matching entry's, in
        creation order, later ones overriding earlier ones."""
        fqn = fully_qualified_name(node_name, namespace)
        out: dict[str, Any] = {}
        for entry, params in self.entries.items():
            if node_name_matches(entry, fqn):
                out.update(params)
        return out

    def has_node_entry(self, node_name: str, namespace: str = "") -> bool:
        """Whether an entry other than the catch-all ``/**`` applies to the node."""
        fqn = fully_qualified_name(node_name, namespace)
        return any(e not in ("/**", "**") and node_name_matches(e, fqn) for e in self.entries)


def load_params_file(path: str | Path, node_name: str, namespace: str = "") -> dict[str, Any]:
    """Flat dotted parameters of the node ``namespace/node_name`` from one ROS 2 params file
    (:class:`ParameterStore`). Raises :class:`ConfigError` on unreadable or malformed files;
    warns (:class:`ParamsFileWarning`) when a section's node name is a near miss of
    ``node_name`` (``/**/identifer``) and so applies to no node here."""
    import difflib
    import warnings

    store = ParameterStore()
    store.read_file(path)
    fqn = fully_qualified_name(node_name, namespace)
    for entry in store.entries:
        last = entry.rstrip("/").rsplit("/", 1)[-1]
        # a typo: about as long as the name and close to it; a longer name that starts with it
        # (identifier_fast, identifier2: another node's section) is not one
        if last not in ("*", "**", node_name) and not node_name_matches(entry, fqn) \
                and not last.startswith(node_name) and abs(len(last) - len(node_name)) <= 2 \
                and difflib.SequenceMatcher(None, last, node_name).ratio() >= 0.8:
            warnings.warn(f"params file {path}: section {entry!r} applies to no node named "
                          f"{node_name!r} (did you mean {node_name!r}?); it is ignored, as rcl "
                          "ignores it", ParamsFileWarning, stacklevel=2)
    return store.for_node(node_name, namespace)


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
from payload_id.identification.pipeline import (METHODS, ConfigFieldError,  # noqa: E402
                                                IdentifierConfig)
from payload_id.model.parameters import (PAYLOAD_INERTIA_MAX, PAYLOAD_MASS_MAX,  # noqa: E402
                                         ParameterRangeError, PlantParameters)
from payload_id.model.sensors import KINDS, SensorConfigError, SensorSet  # noqa: E402
from payload_id.nodes.params import (ParameterError, ParameterSpec,  # noqa: E402
                                     ParamsFileWarning, check_ros_types, resolve)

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
    ParameterSpec("payload.mass", _P.payload_mass, "payload mass m_e [kg]", 0.0,
                  PAYLOAD_MASS_MAX),
    ParameterSpec("payload.inertia", _P.payload_inertia,
                  "payload moment of inertia J_e about its centre of mass [kg m^2]", 0.0,
                  PAYLOAD_INERTIA_MAX),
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
    """IdentifierConfig from resolved flat parameters (plant.*, sensors.*, identification.*;
    ``nominal_payload_*`` when present: :attr:`IdentifierConfig.nominal_payload`)."""
    plant = plant_from_params(params, with_payload=False)
    sensors = sensors_from_params(params, plant)
    g = lambda k: params[f"identification.{k}"]  # noqa: E731
    nominal = ((params["nominal_payload_mass"], params["nominal_payload_inertia"])
               if "nominal_payload_mass" in params else None)
    try:
        return IdentifierConfig(
            plant=plant, sensors=sensors, method=g("method"),
            observer_order=g("observer_order") or None, era_alpha=g("era_alpha"),
            era_beta=g("era_beta"), order=g("order") or None,
            rigid_frequency=g("rigid_frequency"), max_relative_sd=g("max_relative_sd"),
            max_frequency_mismatch=g("max_frequency_mismatch"), nominal_payload=nominal)
    except ConfigFieldError as exc:
        name = ("nominal_payload_mass" if exc.field == "nominal_payload"
                else f"identification.{exc.field}")
        raise ParameterError(name, str(exc)) from exc
    except ValueError as exc:
        raise ParameterError("identification", str(exc)) from exc


def load_identifier_params(path: str | Path | None, node_name: str = "identifier",
                           overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The identification's parameters (plant, sensors, ``identification.*``,
    ``sample_rate``, and the node's ``nominal_payload_*``, the prior of the window checks) of a
    ROS 2 params file (``/**`` and ``identifier`` sections), resolved and range-checked as the
    node resolves them.

    Every name in those sections is checked as the identifier node checks it, also the node's
    own (``window``, ``hop``, ...) that identification does not use: a misspelled key
    (``plant.densty``, ``identification.methd``) is a :class:`ParameterError`, not a default
    silently used in its place."""
    from payload_id.nodes.identifier import IdentifierNode

    raw = load_params_file(find_msg_config(str(path)), node_name) if path else {}
    check_ros_types(IdentifierNode.PARAMETERS, raw)  # a file that also starts the ROS 2 node
    raw.update(overrides or {})
    full = resolve(IdentifierNode.PARAMETERS, raw)  # the node's names: raises on an unknown one
    specs = PLANT_PARAMETERS + SENSOR_PARAMETERS + IDENTIFICATION_PARAMETERS + TIME_PARAMETERS
    keep = {s.name for s in specs} | {"nominal_payload_mass", "nominal_payload_inertia"}
    return {k: v for k, v in full.items() if k in keep}


def load_identifier_config(path: str | Path | None, node_name: str = "identifier",
                           overrides: dict[str, Any] | None = None) -> IdentifierConfig:
    """IdentifierConfig from a ROS 2 params file (:func:`load_identifier_params`)."""
    return identifier_config_from_params(load_identifier_params(path, node_name, overrides))
