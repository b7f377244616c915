"""The binary interface of the native RTI kernel (``rti_kernel.c``), defined once, here.

Everything C and Python exchange is described by the Python definitions below and
rendered into the C header that precedes the kernel at build time (:func:`c_header`):

- :class:`RtiWeights`: the weights and limits of (13) the kernel reads;
- :class:`RtiInfo`: what one call reports (SQP and QP iterations run, status, violation, step);
- :class:`StageLayout`: the outputs of the CasADi stage function, their sizes read from the
  function itself, rendered as the C struct ``StageOut`` (one array field per output) and
  mirrored by a ``ctypes.Structure`` of the same fields;
- the stage variable layout z_k = (x_k, u^R_k, u^H_k, delta_k) of :mod:`.nmpc`.

The library reports ``sizeof`` of each struct so that a mismatch is caught at load time.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import casadi as ca

from .errors import PlannerBuildError
from .nmpc import NU, NX

__all__ = [
    "STAGE_OUTPUTS",
    "STATUS",
    "Z_LAYOUT",
    "RtiInfo",
    "RtiWeights",
    "StageLayout",
    "StageOutput",
    "c_header",
    "c_struct",
    "stage_layout",
]

# z_k = (x_k, u_k) with u_k = (u^R_k, u^H_k, delta_k): name -> (first index, length)
Z_LAYOUT: dict[str, tuple[int, int]] = {"X": (0, NX), "UR": (NX, 2), "UH": (NX + 2, 2), "DELTA": (NX + 4, 1)}
NZ = NX + NU

# the stage function's outputs, in its output order: (name, meaning); sizes come from the function
STAGE_OUTPUTS: tuple[tuple[str, str], ...] = (
    ("f", "f(x_k, u_k): the next state of (1) with the unicycle (3) [m, m, rad]"),
    ("df_dz", "df/dz_k, NX x NZ, column-major"),
    ("phi", "phi(x_k, u^H_k, theta-hat) of (6), the human-action equality"),
    ("dphi_dz", "dphi/dz_k, 2 x NZ, column-major"),
    ("ineq", "inequality rows (>= 0): CBF (10)/(11) with slack, then the inner barrier [m]"),
    ("dineq_dz", "d ineq/dz_k, NIN x NZ, column-major"),
    ("e", "tracking error x_k - x^ref_k, yaw wrapped [m, m, rad]"),
)

# return codes of rti_iterate (also RtiInfo.status): name -> code
STATUS: dict[str, int] = {"ok": 0, "qp_failed": 1, "stage_eval_failed": 2, "singular_dphi_duh": 3}


class RtiWeights(ctypes.Structure):
    """Weights and limits of the NLP (13) as the kernel reads them (C: ``RtiWeights``)."""

    _fields_ = [
        ("q", ctypes.c_double * 3),
        ("p", ctypes.c_double * 3),
        ("r", ctypes.c_double * 2),
        ("rh", ctypes.c_double * 2),
        ("w_slack", ctypes.c_double),
        ("v_max", ctypes.c_double),
        ("omega_max", ctypes.c_double),
        ("prox", ctypes.c_double),
        ("prox_u", ctypes.c_double),
    ]
    DOC = {
        "q": "Q^R diagonal (x, y, yaw) of the stage cost (13) [1/m^2, 1/m^2, 1/rad^2]",
        "p": "P^R diagonal (x, y, yaw) of the terminal cost (13) [1/m^2, 1/m^2, 1/rad^2]",
        "r": "R^R diagonal (v, omega) on u^R [s^2/m^2, s^2/rad^2]",
        "rh": "R^H diagonal (v, omega) on u^H [s^2/m^2, s^2/rad^2]",
        "w_slack": "w of (13) on the CBF slack delta [1/m^2]",
        "v_max": "U^R box: |v^R| <= v_max [m/s]",
        "omega_max": "U^R box: |omega^R| <= omega_max [rad/s]",
        "prox": "proximal (Levenberg-Marquardt) weight added to the Hessian on the state steps",
        "prox_u": "the same on the input steps (u^R, u^H)",
    }


class RtiInfo(ctypes.Structure):
    """What one ``rti_iterate`` call reports (C: ``RtiInfo``)."""

    _fields_ = [
        ("sqp_iterations", ctypes.c_int),
        ("qp_iterations", ctypes.c_int),
        ("status", ctypes.c_int),
        ("violation", ctypes.c_double),
        ("step", ctypes.c_double),
    ]
    DOC = {
        "sqp_iterations": "Gauss-Newton SQP iterations run (each solves, or fails, one QP)",
        "qp_iterations": "interior-point iterations over all those QPs",
        "status": "one of STATUS",
        "violation": "max constraint violation of (13) at the returned iterate [m, or residual units]; inf if unknown",
        "step": "inf-norm of the last SQP step",
    }


@dataclass(frozen=True)
class StageOutput:
    """One output of the stage function: a dense rows x cols matrix (column-major)."""

    name: str
    doc: str
    rows: int
    cols: int
    offset: int  # in doubles from the start of StageOut

    @property
    def size(self) -> int:
        return self.rows * self.cols


@dataclass(frozen=True)
class StageLayout:
    """The stage function's outputs, laid out one after another (no padding: all doubles)."""

    outputs: tuple[StageOutput, ...]

    @property
    def size(self) -> int:
        """Doubles in one StageOut."""
        return sum(o.size for o in self.outputs)

    @property
    def nin(self) -> int:
        """Inequality rows of a stage (NIN)."""
        return self.output("ineq").rows

    def output(self, name: str) -> StageOutput:
        """The output called ``name``."""
        for o in self.outputs:
            if o.name == name:
                return o
        raise PlannerBuildError.choice("stage output", name, [o.name for o in self.outputs])

    def ctypes_struct(self) -> type[ctypes.Structure]:
        """A ``ctypes.Structure`` with the fields of the C ``StageOut``."""
        fields = [(o.name, ctypes.c_double * o.size) for o in self.outputs]
        return type("StageOut", (ctypes.Structure,), {"_fields_": fields})


def stage_layout(fun: ca.Function) -> StageLayout:
    """The layout of ``fun``'s outputs, which must be :data:`STAGE_OUTPUTS` in that order."""
    if fun.n_out() != len(STAGE_OUTPUTS):
        raise PlannerBuildError(
            f"stage function {fun.name()!r}: {fun.n_out()} outputs, the kernel reads {len(STAGE_OUTPUTS)} "
            f"({', '.join(name for name, _ in STAGE_OUTPUTS)})"
        )
    outs, off = [], 0
    for i, (name, doc) in enumerate(STAGE_OUTPUTS):
        rows, cols = fun.size_out(i)
        outs.append(StageOutput(name, doc, int(rows), int(cols), off))
        off += int(rows) * int(cols)
    return StageLayout(tuple(outs))


_C_TYPES: dict[object, str] = {ctypes.c_double: "double", ctypes.c_int: "int"}


def c_struct(cls: type[ctypes.Structure]) -> str:
    """The C typedef of a flat ``ctypes.Structure`` (scalar and 1-D array fields), with its DOC."""
    doc: dict[str, str] = getattr(cls, "DOC", {})
    lines = [f"/* {(cls.__doc__ or '').strip()} */", "typedef struct {"]
    for field in cls._fields_:
        name, typ = field[0], field[1]
        length: int | None = getattr(typ, "_length_", None)
        base = typ._type_ if length is not None else typ  # type: ignore[union-attr]
        decl = f"{_C_TYPES[base]} {name}" + (f"[{length}]" if length is not None else "")
        lines.append(f"  {decl + ';':24s} /* {doc.get(name, '')} */")
    lines.append(f"}} {cls.__name__};")
    return "\n".join(lines)


def c_header(layout: StageLayout, fun_name: str, sz_iw: int, sz_w: int) -> str:
    """The C header the kernel is compiled with: sizes, indices, StageOut, RtiWeights, RtiInfo."""
    d = [
        "/* Generated by services/planner/core/rti_layout.py from the stage function; do not edit. */",
        f"#define STAGE_FUN {fun_name}",
        f"#define STAGE_IW {sz_iw}  /* integer work of the stage function */",
        f"#define STAGE_W {sz_w}  /* real work of the stage function */",
        f"#define NX {NX}  /* state x_k = (p_x, p_y, alpha) */",
        f"#define NZ {NZ}  /* stage variables z_k = (x_k, u^R_k, u^H_k, delta_k) */",
    ]
    for name, (start, n) in Z_LAYOUT.items():
        d.append(f"#define Z_{name} {start}  /* {n} entr{'y' if n == 1 else 'ies'} */")
    d.append(f"#define NIN {layout.nin}  /* inequality rows of a stage */")
    for o in layout.outputs:
        d.append(f"#define {o.name.upper()}_ROWS {o.rows}")
    d.append("/* the stage function's outputs, one field each (CasADi writes res[i] -> field i) */")
    d.append("typedef struct {")
    for o in layout.outputs:
        d.append(f"  {'double ' + o.name + f'[{o.size}];':24s} /* {o.doc} */")
    d.append("} StageOut;")
    d.append(f"#define STAGE_N_OUT {len(layout.outputs)}")
    d.append("#define STAGE_RES(o) {" + ", ".join(f"(o)->{o.name}" for o in layout.outputs) + "}")
    for name, code in STATUS.items():
        d.append(f"#define RTI_{name.upper()} {code}")
    d += [c_struct(RtiWeights), c_struct(RtiInfo), ""]
    return "\n".join(d)
