"""Run the window-only UI headless (issue 11 §7): panels, operator dialogs, the modal loop and the
viewport overlay, with recording stand-ins for what only a window has — a panel's layout, the
window manager's timer/modal/dialog functions, the status bar, events, and the ``gpu`` / ``blf``
modules — that check every call against Blender's own description of it:

* :class:`RecordingLayout` — every ``UILayout`` function by ``bpy.types.UILayout.bl_rna.functions``
  (function and keyword names, required arguments, each value's type, range and enum items —
  icons included), every attribute set by ``UILayout.bl_rna.properties``, each
  ``prop(data, name)`` by ``data.bl_rna.properties`` (and ``prop_enum``'s value by that
  property's items), each ``operator(idname)`` by the registered operators (and the properties
  set on what it returns by that operator's RNA);
* :class:`RecordingWindowManager`, :class:`RecordingWorkspace`, :class:`EventStandIn` — by
  ``WindowManager.bl_rna.functions``, ``WorkSpace.status_text_set``'s signature, ``Event``'s
  enums; property reads go to the real window manager;
* :class:`OperatorStandIn` — the registered operator class's own methods on an object holding
  its RNA properties (checked by the registered operator's RNA) and a recording ``report`` (checked by
  ``Operator.bl_rna.functions['report']``);
* :class:`RecordingGPU`, :class:`RecordingBLF`, :func:`recording_batch_for_shader` — by the real
  ``gpu`` / ``blf`` functions' own signatures (their ``.. function::`` docstrings), the enum
  values those docstrings list, the built-in shaders' attributes and uniforms from ``gpu.shader``'s
  docstring, and ``gpu_extras.batch.batch_for_shader``'s signature;
* :class:`RNAStandIn` — a ``Region`` / ``RegionView3D`` holding given values, readable only
  under names their RNA has.

Nothing of the add-on is replaced: the panels, operators and overlay run as they are, on the
real ``bpy.data``; the stand-ins only take the place of the window.
"""
from __future__ import annotations

import ast
import contextlib
import inspect
import math
import re
import types

import bpy

LAYOUT_RNA = bpy.types.UILayout.bl_rna


class UICheckError(AssertionError):
    """A call that Blender would refuse (or that does not exist)."""


# ------------------------------------------------------------------------------ RNA values
def _is_struct(v) -> bool:
    return isinstance(v, bpy.types.bpy_struct)


def check_value(prop, value, where: str):
    """``value`` is acceptable for the RNA property/parameter ``prop`` (type, range, items)."""
    t = prop.type
    if value is None and t == "POINTER" and not prop.is_never_none:
        return
    if t == "STRING":
        if not isinstance(value, str):
            raise UICheckError(f"{where}: expected a str, got {type(value).__name__} {value!r}")
    elif t == "BOOLEAN":
        if getattr(prop, "is_array", False) or getattr(prop, "array_length", 0):
            return
        if not isinstance(value, bool):
            raise UICheckError(f"{where}: expected a bool, got {type(value).__name__} {value!r}")
    elif t in ("INT", "FLOAT"):
        if getattr(prop, "array_length", 0):
            return
        ok = (int,) if t == "INT" else (int, float)
        if isinstance(value, bool) or not isinstance(value, ok):
            raise UICheckError(f"{where}: expected {t.lower()}, got {type(value).__name__} {value!r}")
        if t == "FLOAT" and not math.isfinite(value):
            raise UICheckError(f"{where}: non-finite {value!r}")
        if not (prop.hard_min <= value <= prop.hard_max):
            raise UICheckError(f"{where}: {value!r} outside [{prop.hard_min}, {prop.hard_max}]")
    elif t == "ENUM":
        ids = {i.identifier for i in prop.enum_items}
        vals = set(value) if prop.is_enum_flag else {value}
        if prop.is_enum_flag and not isinstance(value, (set, frozenset)):
            raise UICheckError(f"{where}: expected a set of {sorted(ids)[:5]}…, got {value!r}")
        bad = [v for v in vals if not isinstance(v, str) or (ids and v not in ids)]
        if bad:
            raise UICheckError(f"{where}: {bad} not among the {len(ids)} items of '{prop.identifier}'")
    elif t == "POINTER":
        if getattr(value, "stands_for", None) in (prop.fixed_type.identifier, "AnyType") or \
                (prop.fixed_type.identifier == "AnyType" and hasattr(value, "stands_for")):
            return                      # the harness's stand-in for that very type
        if not _is_struct(value):
            raise UICheckError(f"{where}: expected a {prop.fixed_type.identifier}, got "
                               f"{type(value).__name__}")


def bind(fn_rna, args, kwargs, where: str) -> dict:
    """Arguments of an RNA function call by parameter name, checked (outputs are not arguments)."""
    inputs = [p for p in fn_rna.parameters if not p.is_output]
    if len(args) > len(inputs):
        raise UICheckError(f"{where}: {len(args)} positional arguments, the function takes {len(inputs)}")
    names = [p.identifier for p in inputs]
    bound = dict(zip(names, args))
    for k, v in kwargs.items():
        if k not in names:
            raise UICheckError(f"{where}: no keyword '{k}' (has {names})")
        if k in bound:
            raise UICheckError(f"{where}: '{k}' given twice")
        bound[k] = v
    for p in inputs:
        if p.is_required and p.identifier not in bound:
            raise UICheckError(f"{where}: required '{p.identifier}' missing")
        if p.identifier in bound:
            check_value(p, bound[p.identifier], f"{where}({p.identifier}=…)")
    return bound


def operator_rna(idname: str, where: str):
    """The RNA of a registered operator ``module.name``."""
    mod, _, name = idname.partition(".")
    if not mod or not name:
        raise UICheckError(f"{where}: '{idname}' is not an operator idname")
    try:
        return getattr(getattr(bpy.ops, mod), name).get_rna_type()
    except (AttributeError, KeyError):
        raise UICheckError(f"{where}: operator '{idname}' is not registered") from None


def rna_properties(data):
    if isinstance(data, OperatorStandIn):
        return data.rna.properties
    return data.bl_rna.properties


# ------------------------------------------------------------------------------ layout
class OperatorProperties:
    """What ``layout.operator()`` returns: setting a property checks the operator's RNA."""

    def __init__(self, rna, where):
        object.__setattr__(self, "_rna", rna)
        object.__setattr__(self, "_where", where)
        object.__setattr__(self, "values", {})

    def __setattr__(self, name, value):
        p = self._rna.properties.get(name)
        if p is None:
            raise UICheckError(f"{self._where}: operator has no property '{name}'")
        check_value(p, value, f"{self._where}.{name}")
        self.values[name] = value


class RecordingLayout:
    """A ``UILayout`` that records and checks; children for every sub-layout."""

    def __init__(self, path="layout"):
        object.__setattr__(self, "path", path)
        object.__setattr__(self, "calls", [])      # (function name, bound arguments, child or None)
        object.__setattr__(self, "attrs", {})

    def __getattr__(self, name):
        if name in LAYOUT_RNA.functions:
            return lambda *a, **kw: self._call(name, a, kw)
        p = LAYOUT_RNA.properties.get(name)
        if p is not None:
            return self.attrs.get(name, p.default)
        raise UICheckError(f"{self.path}: UILayout has no attribute or function '{name}'")

    def __setattr__(self, name, value):
        p = LAYOUT_RNA.properties.get(name)
        if p is None or name == "rna_type":
            raise UICheckError(f"{self.path}: UILayout has no property '{name}'")
        if p.is_readonly:
            raise UICheckError(f"{self.path}: UILayout.{name} is read-only")
        check_value(p, value, f"{self.path}.{name}")
        self.attrs[name] = value

    def _call(self, name, args, kwargs):
        fn = LAYOUT_RNA.functions[name]
        where = f"{self.path}.{name}"
        b = bind(fn, args, kwargs, where)
        if "data" in b and "property" in b:
            props = rna_properties(b["data"])
            prop = props.get(b["property"])
            if prop is None:
                raise UICheckError(f"{where}: {type(b['data']).__name__} has no property '{b['property']}'")
            if name == "prop_enum":
                ids = {i.identifier for i in prop.enum_items}
                if b.get("value") not in ids:
                    raise UICheckError(f"{where}: '{b.get('value')}' is not an item of '{b['property']}'")
        if name.startswith("operator"):
            b["_rna"] = operator_rna(b["operator"], where)
        child = None
        outs = [p for p in fn.parameters if p.is_output]
        if any(p.identifier == "layout" for p in outs):
            child = RecordingLayout(f"{self.path}.{name}[{len(self.calls)}]")
        elif name == "operator":
            child = OperatorProperties(b["_rna"], f"{where}('{b['operator']}')")
        self.calls.append((name, b, child))
        return child

    # -- reading what was drawn ----------------------------------------------------------------
    def walk(self):
        """Every ``(function name, arguments, layout path)`` drawn, depth first."""
        for name, b, child in self.calls:
            yield name, b, self.path
            if isinstance(child, RecordingLayout):
                yield from child.walk()

    def labels(self) -> list:
        return [b.get("text", "") for n, b, _ in self.walk() if n == "label"]

    def operators(self) -> list:
        return [b["operator"] for n, b, _ in self.walk() if n == "operator"]

    def props(self) -> list:
        return [b["property"] for n, b, _ in self.walk() if n == "prop"]

    def find(self, fn_name) -> list:
        return [b for n, b, _ in self.walk() if n == fn_name]

    def child_attrs(self) -> list:
        out = [self.attrs]
        for _n, _b, child in self.calls:
            if isinstance(child, RecordingLayout):
                out += child.child_attrs()
        return out


class PanelStandIn:
    """What a panel's ``draw`` gets as ``self``: its ``layout``, and the class's attributes."""

    def __init__(self, cls, layout):
        self._cls = cls
        self.layout = layout

    def __getattr__(self, name):
        return getattr(self._cls, name)


@contextlib.contextmanager
def space(kind: str):
    """A context whose area is a real ``kind`` editor of the window's screen (an area of the
    screen is switched to it when there is none) and whose region is its sidebar."""
    win = bpy.context.window_manager.windows[0]
    areas = [a for a in win.screen.areas if a.type == kind]
    if not areas:
        area = next(a for a in win.screen.areas if a.type not in ("VIEW_3D", "PROPERTIES"))
        area.type = kind
        areas = [area]
    area = areas[0]
    region = next(r for r in area.regions if r.type == "UI")
    with bpy.context.temp_override(window=win, area=area, region=region):
        yield bpy.context


def draw_panel(cls, context):
    """``poll`` / ``draw_header`` / ``draw`` of a registered panel class with recording layouts:
    ``None`` when ``poll`` says no, else ``(header layout or None, body layout)``."""
    if not getattr(bpy.types, cls.bl_idname, None) is cls:
        raise UICheckError(f"{cls.bl_idname} is not registered")
    if hasattr(cls, "poll") and not cls.poll(context):
        return None
    header = None
    if hasattr(cls, "draw_header"):
        header = RecordingLayout(f"{cls.bl_idname}.header")
        cls.draw_header(PanelStandIn(cls, header), context)
    body = RecordingLayout(cls.bl_idname)
    cls.draw(PanelStandIn(cls, body), context)
    return header, body


def draw_all_panels(panel_classes) -> dict:
    """Every panel in its own editor: ``{bl_idname: None | (header, body)}``."""
    out = {}
    for cls in panel_classes:
        with space(cls.bl_space_type) as ctx:
            out[cls.bl_idname] = draw_panel(cls, ctx)
    return out


# ------------------------------------------------------------------------------ operators, window
class OperatorStandIn:
    """The instance Blender would make of a registered operator class: its RNA properties (set
    and read as attributes, checked by the registered operator's RNA), its methods bound to this object, plain
    Python attributes as Blender allows, and a recording :meth:`report`."""

    stands_for = "Operator"

    def __init__(self, cls, **props):
        if not getattr(bpy.types, cls.__name__, None) is cls:
            raise UICheckError(f"{cls.__name__} is not registered")
        rna = operator_rna(cls.bl_idname, cls.__name__)
        object.__setattr__(self, "_cls", cls)
        object.__setattr__(self, "rna", rna)
        object.__setattr__(self, "values", {p.identifier: _default(p) for p in rna.properties
                                            if p.identifier != "rna_type"})
        object.__setattr__(self, "reports", [])
        object.__setattr__(self, "layout", None)
        for k, v in props.items():
            setattr(self, k, v)

    def __getattr__(self, name):
        if name in self.values:
            return self.values[name]
        attr = getattr(self._cls, name)
        if isinstance(attr, types.FunctionType):
            return types.MethodType(attr, self)
        return attr

    def __setattr__(self, name, value):
        p = self.rna.properties.get(name)
        if p is not None:
            check_value(p, value, f"{self._cls.__name__}.{name}")
            self.values[name] = value
        else:
            object.__setattr__(self, name, value)

    def report(self, type, message):
        fn = bpy.types.Operator.bl_rna.functions["report"]
        bind(fn, (type, message), {}, f"{self._cls.__name__}.report")
        self.reports.append((next(iter(type)), message))


def _default(p):
    if p.type == "ENUM":
        return set(p.default_flag) if p.is_enum_flag else p.default
    return p.default if not getattr(p, "array_length", 0) else tuple(p.default_array)


class EventStandIn:
    """An event of a given type and value (checked by ``bpy.types.Event``'s enums)."""

    def __init__(self, type, value="NOTHING"):
        props = bpy.types.Event.bl_rna.properties
        check_value(props["type"], type, "Event.type")
        check_value(props["value"], value, "Event.value")
        self.type, self.value = type, value


class TimerStandIn:
    stands_for = "Timer"

    def __init__(self, time_step):
        self.time_step = float(time_step)


class RecordingWindowManager:
    """The real window manager for every property; its functions recorded and checked by
    ``WindowManager.bl_rna.functions`` (timers handed out must come back to ``event_timer_remove``)."""

    def __init__(self, real):
        self._real = real
        self.calls = []
        self.timers = []
        self.handlers = []

    def __getattr__(self, name):
        fn = bpy.types.WindowManager.bl_rna.functions.get(name)
        if fn is None:
            return getattr(self._real, name)

        def call(*a, **kw):
            b = bind(fn, a, kw, f"WindowManager.{name}")
            self.calls.append((name, b))
            if name == "event_timer_add":
                t = TimerStandIn(b["time_step"])
                self.timers.append(t)
                return t
            if name == "event_timer_remove":
                if b["timer"] not in self.timers:
                    raise UICheckError("event_timer_remove: not a timer this window manager handed out")
                self.timers.remove(b["timer"])
                return None
            if name == "modal_handler_add":
                self.handlers.append(b["operator"])
                return True
            if name.startswith("invoke_"):
                return {"RUNNING_MODAL"}
            raise UICheckError(f"WindowManager.{name}: not stood in for by the harness")
        return call

    def names(self) -> list:
        return [n for n, _ in self.calls]


class RecordingWorkspace:
    """The real workspace, with ``status_text_set`` recorded (checked by its signature)."""

    def __init__(self, real):
        self._real = real
        self.status = []
        self._sig = inspect.signature(bpy.types.WorkSpace.status_text_set)

    def status_text_set(self, *a, **kw):
        self._sig.bind(self, *a, **kw)
        text = (a + tuple(kw.values()))[0]
        if text is not None and not isinstance(text, str) and not callable(text):
            raise UICheckError(f"status_text_set: text must be a str, None or a function, got {text!r}")
        self.status.append(text)

    def __getattr__(self, name):
        return getattr(self._real, name)


class ContextStandIn:
    """``bpy.context`` with some members given (each must be a member of ``bpy.types.Context``)."""

    def __init__(self, real, **members):
        for k in members:
            if k not in bpy.types.Context.bl_rna.properties:
                raise UICheckError(f"Context has no member '{k}'")
        self._real, self._members = real, members

    def __getattr__(self, name):
        if name in self._members:
            return self._members[name]
        return getattr(self._real, name)


def window_context(real=None):
    """A context with a recording window manager and workspace (and the real window)."""
    real = real or bpy.context
    return ContextStandIn(real, window_manager=RecordingWindowManager(real.window_manager),
                          workspace=RecordingWorkspace(real.workspace))


@contextlib.contextmanager
def event_loop(monkeypatch):
    """What a window has and the bpy module has not: an event loop that will deliver the modal
    run's timer events.  Only ``job.has_event_loop`` changes; the loop itself is the test's."""
    from path_warp_gradient.blender import job
    monkeypatch.setattr(job, "has_event_loop", lambda context: getattr(context, "window", None) is not None)
    yield


class RNAStandIn:
    """An instance of a bpy type (``Region``, ``RegionView3D``) holding given values: only names
    in that type's RNA can be read, and the values are checked by it."""

    def __init__(self, bpy_type, **values):
        props = bpy_type.bl_rna.properties
        for k, v in values.items():
            p = props.get(k)
            if p is None:
                raise UICheckError(f"{bpy_type.__name__} has no property '{k}'")
            if p.type not in ("FLOAT",) or not getattr(p, "array_length", 0):
                check_value(p, v, f"{bpy_type.__name__}.{k}")
        self._type, self._values = bpy_type, values

    def __getattr__(self, name):
        if name in self._values:
            return self._values[name]
        if name in self._type.bl_rna.properties:
            raise UICheckError(f"{self._type.__name__}.{name} read but not given to the stand-in")
        raise UICheckError(f"{self._type.__name__} has no attribute '{name}'")


# ------------------------------------------------------------------------------ gpu / blf
_DOC_SIG = re.compile(r"\.\. (?:function|method|class):: (\w+)\((.*)\)")


class DocSignature:
    """A C function's signature and the enum values its docstring lists for its arguments."""

    def __init__(self, fn, qualname):
        doc = inspect.getdoc(fn) or ""
        m = _DOC_SIG.search(doc)
        if m is None:
            raise UICheckError(f"{qualname}: no signature in its docstring")
        params = m.group(2)
        tree = ast.parse(f"def f({params}): pass")
        self.sig = _signature_of(tree.body[0].args)
        self.qualname = qualname
        self.choices = {}
        for arg, block in re.findall(r":arg (\w+):(.*?)(?=\n\s*:(?:arg|type|return|rtype)|\Z)", doc, re.S):
            toks = re.findall(r"``([A-Z0-9_]+)``", block)
            if toks:
                self.choices[arg] = set(toks)

    def check(self, args, kwargs) -> dict:
        try:
            b = self.sig.bind(*args, **kwargs)
        except TypeError as e:
            raise UICheckError(f"{self.qualname}{self.sig}: {e}") from None
        b.apply_defaults()
        for arg, allowed in self.choices.items():
            if arg in b.arguments and b.arguments[arg] is not None and b.arguments[arg] not in allowed:
                raise UICheckError(f"{self.qualname}: {arg}={b.arguments[arg]!r} not in {sorted(allowed)}")
        return dict(b.arguments)


def _signature_of(a: ast.arguments) -> inspect.Signature:
    P = inspect.Parameter
    params = []
    pos = a.posonlyargs + a.args
    defaults = [None] * (len(pos) - len(a.defaults)) + list(a.defaults)
    for arg, d in zip(pos, defaults):
        params.append(P(arg.arg, P.POSITIONAL_OR_KEYWORD,
                        default=P.empty if d is None else ast.literal_eval(d)))
    for arg, d in zip(a.kwonlyargs, a.kw_defaults):
        params.append(P(arg.arg, P.KEYWORD_ONLY, default=P.empty if d is None else ast.literal_eval(d)))
    return inspect.Signature(params)


def builtin_shaders() -> dict:
    """``{name: (attribute names, uniform names)}`` from ``gpu.shader``'s docstring."""
    import gpu
    out = {}
    for name, attrs, unis in re.findall(r"``(\w+)``\n\s+:Attributes: (.*)\n\s+:Uniforms: (.*)", gpu.shader.__doc__):
        def names(s):
            return [] if s.strip() == "none" else [t.split()[-1] for t in s.split(",")]
        out[name] = (names(attrs), names(unis))
    return out


class Recorded:
    """An object a recorder returned (shader, texture, buffer, batch), with what it was made of."""

    def __init__(self, kind, **info):
        self.kind = kind
        self.__dict__.update(info)


class _RecordingModule:
    """Stands for a module (or a type): attribute ``x`` must exist on the real one, and calling it
    is checked by :class:`DocSignature` of the real ``x``, recorded, and answered by ``answers``."""

    def __init__(self, real, qualname, log, answers=None):
        self._real, self._qualname, self._log, self._answers = real, qualname, log, answers or {}

    def __getattr__(self, name):
        real = getattr(self._real, name)          # AttributeError: Blender has no such function
        sig = DocSignature(real, f"{self._qualname}.{name}")

        def call(*a, **kw):
            b = sig.check(a, kw)
            self._log.append((f"{self._qualname}.{name}", b))
            answer = self._answers.get(name)
            return answer(b) if answer else None
        return call


class RecordingShader:
    def __init__(self, name, log):
        import gpu
        self.name, self._log = name, log
        self.attributes, self.uniforms = builtin_shaders()[name]
        self._real = gpu.types.GPUShader
        self.bound = False

    def __getattr__(self, name):
        real = getattr(self._real, name)
        sig = DocSignature(real, f"GPUShader.{name}")

        def call(*a, **kw):
            b = sig.check(a, kw)
            if name == "uniform_sampler":
                if not self.bound:
                    raise UICheckError("uniform_sampler before bind()")
                if b["name"] not in self.uniforms:
                    raise UICheckError(f"shader {self.name} has no uniform '{b['name']}' ({self.uniforms})")
                if getattr(b["texture"], "kind", None) != "texture":
                    raise UICheckError("uniform_sampler: not a GPUTexture")
            if name == "bind":
                self.bound = True
            self._log.append((f"GPUShader.{name}", b))
        return call


class RecordingGPU:
    """``gpu`` with ``state``, ``shader`` and ``types`` recorded and checked; :attr:`log` holds
    every call in order."""

    def __init__(self):
        import gpu
        self.log = []
        self.state = _RecordingModule(gpu.state, "gpu.state", self.log)
        self.shader = _RecordingModule(gpu.shader, "gpu.shader", self.log,
                                       {"from_builtin": self._shader})
        self.types = _RecordingModule(gpu.types, "gpu.types", self.log,
                                      {"Buffer": self._buffer, "GPUTexture": self._texture})

    def _shader(self, b):
        if b["shader_name"] not in builtin_shaders():
            raise UICheckError(f"no built-in shader '{b['shader_name']}'")
        return RecordingShader(b["shader_name"], self.log)

    @staticmethod
    def _buffer(b):
        n = len(b["data"])
        if b["dimensions"] != n:
            raise UICheckError(f"Buffer: dimensions {b['dimensions']} but {n} values")
        return Recorded("buffer", format=b["format"], n=n)

    @staticmethod
    def _texture(b):
        size = tuple(b["size"])
        channels = {"RGBA": 4, "RG": 2, "R": 1}[re.match(r"RGBA|RG|R", b["format"]).group(0)]
        data = b["data"]
        if data is not None and data.n != math.prod(size) * channels:
            raise UICheckError(f"GPUTexture {size} {b['format']}: {data.n} values, expected "
                               f"{math.prod(size) * channels}")
        return Recorded("texture", size=size, format=b["format"])

    def calls(self, qualname) -> list:
        return [b for n, b in self.log if n == qualname]


class RecordingBLF(_RecordingModule):
    def __init__(self):
        import blf
        self.log = []
        super().__init__(blf, "blf", self.log,
                         {"dimensions": lambda b: (6.0 * len(b["text"]), 11.0)})


def recording_batch_for_shader(log):
    """``gpu_extras.batch.batch_for_shader`` recorded: its signature, the primitive type its
    docstring names, the content's attributes against the shader's, equal lengths, indices in range."""
    from gpu_extras.batch import batch_for_shader as real
    sig = inspect.signature(real)
    kinds = set(re.findall(r"'(\w+)'", real.__doc__.split(":type type:")[0].split(":arg type:")[1]))

    def batch_for_shader(*a, **kw):
        b = sig.bind(*a, **kw)
        b.apply_defaults()
        shader, kind, content, indices = (b.arguments[k] for k in ("shader", "type", "content", "indices"))
        if kind not in kinds:
            raise UICheckError(f"batch_for_shader: type {kind!r} not in {sorted(kinds)}")
        if set(content) != set(shader.attributes):
            raise UICheckError(f"batch_for_shader: content {sorted(content)} but shader {shader.name} "
                               f"has attributes {shader.attributes}")
        lens = {len(v) for v in content.values()}
        if len(lens) != 1:
            raise UICheckError("batch_for_shader: Length mismatch for 'content' values")
        n = lens.pop()
        for k, v in content.items():
            for item in v:
                if not all(isinstance(x, float) and math.isfinite(x) for x in item):
                    raise UICheckError(f"batch_for_shader: {k} holds {item!r}")
        if indices is not None and not all(0 <= i < n for tri in indices for i in tri):
            raise UICheckError("batch_for_shader: index out of range")
        log.append(("batch_for_shader", dict(b.arguments)))
        batch = Recorded("batch", content=content, shader=shader)

        def draw(shader=None):
            DocSignature(__import__("gpu").types.GPUBatch.draw, "GPUBatch.draw").check((shader,), {})
            if shader is not None and not shader.bound:
                raise UICheckError("GPUBatch.draw: shader not bound")
            log.append(("GPUBatch.draw", {"shader": shader, "content": content}))
        batch.draw = draw
        return batch
    return batch_for_shader
