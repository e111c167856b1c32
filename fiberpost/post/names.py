"""The text a program is made of that comes from data: names checked against the target language, comments cleaned.

Every string a template prints that is not fiberpost's own (program, module
and routine names, the cell name, signal and unit names) passes through here
before anything is rendered. A name is refused, never changed: one
:class:`~fiberpost.post.base.PostError` naming where it came from, the value
and the rule. Comment text is a single printable line.
"""

from __future__ import annotations

import re

from .base import PostError, own_drive_axes


class IllegalName(PostError):
    """A name from the cell, an option or a file is not legal where the program would print it."""


KRL_LENGTH = 24
RAPID_LENGTH = 32

KRL_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
"""Letters, digits and _, not starting with a digit (FACTS.md, KUKA KRL). ``$`` starts the controller's system
variables ($OUT, $TOOL) and is refused in a user's name."""
RAPID_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
"""A letter, then letters, digits and _ (FACTS.md, ABB RAPID)."""

KRL_RESERVED = frozenset("""
    AND ANIN ANOUT B_AND B_EXOR B_NOT B_OR BOOL BRAKE CASE CAST_FROM CAST_TO CHAR CIRC CIRC_REL CONST
    CONTINUE C_DIS C_ORI C_PTP C_SPL C_VEL DECL DEF DEFAULT DEFDAT DEFFCT DELAY DO ELSE END ENDDAT ENDFCT
    ENDFOR ENDIF ENDLOOP ENDSPLINE ENDSWITCH ENDWHILE ENUM EXIT EXOR EXT EXTFCT FALSE FOR GLOBAL GOTO HALT IF
    IMPORT INT INTERRUPT IS LIN LIN_REL LOOP MAXIMUM MINIMUM NOT OR PRIO PTP PTP_REL PTP_SPLINE PUBLIC REAL
    REPEAT RESUME RETURN SCIRC SEC SIGNAL SLIN SPLINE SPTP STRUC SWITCH THEN TIME_BLOCK TO TRIGGER TRUE UNTIL
    WAIT WHEN WHILE
""".split())
"""KRL keywords (KSS 8.x): the keyword list of KUKA's "KUKA System Software 8.x, Operating and Programming
Instructions for System Integrators" (chapter "Programming for user group Expert"), the lexer of
antlr/grammars-v4 ``kuka/krl.g4`` and the KSS 8 spline words (FACTS.md). KRL is case-insensitive."""
KRL_OWN = frozenset("BAS AXIS E6AXIS E6POS FRAME LOAD POS FP_COURSE_ON FP_OVERRIDE FP_NOT_READY PULSE".split())
"""Names the programs fiberpost writes use themselves (the BAS routine, the data types it declares, the
guards' flag and interrupt routines of a positioner on its own drive)."""
KRL_POINTS = re.compile(r"X(P\d+|C\d+[LP]\d+|APPROACH|RETRACT|C\d+APPROACH|C\d+RETRACT)", re.IGNORECASE)

RAPID_RESERVED = frozenset("""
    ALIAS AND BACKWARD CASE CONNECT CONST DEFAULT DIV DO ELSE ELSEIF ENDFOR ENDFUNC ENDIF ENDMODULE ENDPROC
    ENDRECORD ENDTEST ENDTRAP ENDWHILE ERROR EXIT FALSE FOR FROM FUNC GOTO IF INOUT LOCAL MOD MODULE NOSTEPIN
    NOT NOVIEW OR PERS PROC RAISE READONLY RECORD RETRY RETURN STEP SYSMODULE TEST THEN TO TRAP TRUE TRYNEXT
    UNDO VAR VIEWONLY WHILE WITH XOR
""".split())
"""RAPID's reserved words: ABB's "Technical reference manual, RAPID kernel", section "Reserved words". RAPID
identifiers are case-insensitive."""
RAPID_OWN = frozenset("main MoveAbsJ SetDO ActUnit DeactUnit jointtarget tooldata fine z1 v100 v1000 "
                      "tFiberHead TriggJ TriggIO SetGO SetAO triggdata robtarget wobj0 intnum fpOverride fpReady "
                      "fpReadyE1 fpReadyE2 fpReadyT1 fpOverrideTrap fpReadyTrap OpMode CSpeedOverride WaitDI ITimer "
                      "ISignalDI IDelete StopMove ErrWrite".upper().split())
"""Names the modules fiberpost writes use themselves: the routine main, the instructions, data types, speed and
zone data they name, the tool, the guards' interrupts and traps (axes on their own drives: fpReady, or one
fpReady<axis> per drive)."""
RAPID_POINTS = re.compile(r"j(P\d+|C\d+[LP]\d+|Approach|Retract|C\d+Approach|C\d+Retract)", re.IGNORECASE)

_RULES = {
    "krl": (KRL_LENGTH, KRL_IDENTIFIER, KRL_RESERVED, KRL_OWN, KRL_POINTS,
            "letters, digits and _, not starting with a digit"),
    "rapid": (RAPID_LENGTH, RAPID_IDENTIFIER, RAPID_RESERVED, RAPID_OWN, RAPID_POINTS,
              "a letter, then letters, digits and _"),
}


def identifier(value: object, target: str, source: str, max_length: int | None = None) -> str:
    """``value`` if it is a name the target language accepts where fiberpost prints it; else one error naming
    ``source`` (the key or option it came from), the value and the rule. ``max_length``: a shorter limit
    (room for a suffix the program adds)."""
    length, pattern, reserved, own, points, rule = _RULES[target]
    language = target.upper()
    limit = length if max_length is None else max_length
    if not isinstance(value, str):
        raise IllegalName(f"{source} = {value!r}: a {language} name is text ({rule})")
    if not pattern.fullmatch(value):
        raise IllegalName(f"{source} = {value!r} is not a {language} name: {rule}, on one line")
    if len(value) > limit:
        room = "" if limit == length else f" (with the {length - limit} characters the program adds)"
        raise IllegalName(f"{source} = {value!r} has {len(value)} characters; {language} allows {limit}{room}")
    if value.upper() in reserved:
        raise IllegalName(f"{source} = {value!r} is a {language} reserved word")
    if value.upper() in own or points.fullmatch(value):
        raise IllegalName(f"{source} = {value!r} is a name the {language} program uses itself")
    return value


_UNPRINTABLE = re.compile(r"[^\x20-\x7e\u00a0-\U0010ffff]|[\u2028\u2029\u0085]")


def line_text(value: object, source: str) -> str:
    """A name printed in a comment (the cell's name): one line of printable characters, or one error."""
    text = str(value)
    bad = _UNPRINTABLE.search(text)
    if bad is not None:
        raise IllegalName(f"{source} = {text!r} holds {bad.group()!r}: a name printed in a program comment is "
                         "one line of printable characters")
    return text


def comment_text(value: object) -> str:
    """Free text for a comment (a description): every line break and control character a space, runs of
    spaces one, so it stays one printable comment line."""
    return " ".join(_UNPRINTABLE.sub(" ", str(value)).split())


KRL_OUTPUTS = (1, 4096)
"""$OUT[n]: the KR C4's digital outputs (KSS 8.x machine data $NUM_OUT = 4096)."""


KRL_ANALOG_OUTPUTS = (1, 32)
"""$ANOUT[n]: the KR C4's analog outputs (at most 32, each -1.0 .. 1.0 of the output's range)."""


KRL_INPUTS = (1, 4096)
"""$IN[n]: the KR C4's digital inputs (KSS 8.x machine data $NUM_IN = 4096)."""


def krl_input(value: object, source: str) -> int:
    """An interlock input of ``[controller] inputs`` as a KRL input number; ``source`` names the key."""
    lo, hi = KRL_INPUTS
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise IllegalName(f"{source} = {value!r}: a KRL input number ({lo}..{hi}) is needed")
    return value


def krl_output(value: object, source: str) -> int:
    """A process output of ``[controller] signals`` (or ``tow_outputs``) as a KRL output number; ``source``
    names the key."""
    lo, hi = KRL_OUTPUTS
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise IllegalName(f"{source} = {value!r}: a KRL output number ({lo}..{hi}) is needed")
    return value


TRACK_UNIT = "TRACK1"
"""RAPID: the track's mechanical unit when ``[controller] track_unit`` is not given (the positioner's: ``unit``,
default STN1); each must be the name the controller's configuration gives the unit."""


def program_names(cell, name: str | None, target: str, tows: bool = False) -> dict:
    """:func:`target_names`; a name of [controller] refused in a language other than the vendor's says where
    that language's names go ([controller.rapid])."""
    try:
        return target_names(cell, name, target, tows)
    except IllegalName as exc:
        vendor = str(cell.controller.get("vendor", "")).lower()
        at = f"{cell.path}: " if getattr(cell, "path", None) else ""
        if VENDOR_LANGUAGES.get(vendor, target) == target or not str(exc).startswith(f"{at}[controller] "):
            raise
        raise IllegalName(f"{exc}; a {target.upper()} program of this {vendor} cell takes the names that differ "
                          f"from [controller]'s from [controller.{target}]") from None


VENDOR_LANGUAGES = {"kuka": "krl", "abb": "rapid"}
"""The language of each [controller] vendor's programs, the language its [controller] names are in."""


def target_names(cell, name: str | None, target: str, tows: bool = False) -> dict:
    """Every name of the cell and the options that the target's programs print, checked before anything is
    rendered, from [controller] with [controller.<target>] merged over it (:func:`fiberpost.cell.
    target_controller`; a message names the table the name came from): ``program`` (``--name``, else
    ``program``, else the cell's name in capitals with ``-`` as ``_``), ``cell`` (printed in comments),
    ``signals`` ({key: output}), ``inputs`` ({key: input}; ``positioner_ready.T1`` for one of several
    drives' inputs), ``ready`` ({axis on its own drive: its positioner_ready input}) and, for RAPID, ``unit``
    (the positioner's mechanical unit) and, on a cell with a track, ``track_unit``."""
    from ..cell import target_controller

    at = f"{cell.path}: " if getattr(cell, "path", None) else ""
    controller, came = target_controller(cell.controller, target)

    def label(key: str) -> str:
        """A key as messages name it, with the table it came from: "[controller.rapid] signals.feed"."""
        parts = key.split(".")
        table = next((came[".".join(parts[:n])] for n in range(len(parts), 0, -1) if ".".join(parts[:n]) in came),
                     "[controller]")
        return f"{table} {key}"

    if name is not None:
        program = identifier(name, target, "--name")
    elif controller.get("program") is not None:
        program = identifier(controller["program"], target, f"{at}{label('program')}")
    else:
        program = identifier(cell.name.upper().replace("-", "_"), target,
                             f"{at}name (the default program name; give [controller] program or --name)")
    out = {"program": program, "cell": line_text(cell.name, f"{at}name")}
    signals = dict(controller.get("signals") or {})
    heater = _heater(cell, target, f"{at}[heater] output")
    if heater is not None:
        out["heater"] = heater
    head = getattr(cell, "head", None)
    towed = tows and head is not None
    if towed and "tow_outputs" not in controller:
        raise IllegalName(f"{at}[controller] tow_outputs: missing; the course has tows and the program switches "
                          "each with an output of its own (KRL: the first output number, RAPID: a group output)")
    tows_key = f"{at}{label('tow_outputs')}"
    inputs = _flat_inputs(controller.get("inputs") or {})
    own = own_drive_axes(cell)
    if target == "krl":
        out["signals"] = {k: krl_output(v, f"{at}{label(f'signals.{k}')}") for k, v in signals.items()}
        out["inputs"] = {k: krl_input(v, f"{at}{label(f'inputs.{k}')}") for k, v in inputs.items()}
        out["ready"] = _ready(out["inputs"], own)
        if towed:
            first = krl_output(controller["tow_outputs"], tows_key)
            last = krl_output(first + head.tows - 1, f"{tows_key} (the last of the {head.tows} tows' outputs)")
            taken = {v: k for k, v in out["signals"].items() if first <= v <= last}
            if taken:
                number = min(taken)
                raise IllegalName(f"{tows_key} = {first}: the tows' outputs {first}..{last} take $OUT[{number}] of "
                                  f"signals.{taken[number]}; each output its own")
            out["tow_outputs"] = list(range(first, last + 1))
        return out
    out["signals"] = {k: identifier(v, target, f"{at}{label(f'signals.{k}')}") for k, v in signals.items()}
    out["inputs"] = {k: identifier(v, target, f"{at}{label(f'inputs.{k}')}") for k, v in inputs.items()}
    out["ready"] = _ready(out["inputs"], own)
    outputs = {v.upper(): label(f"signals.{k}") for k, v in out["signals"].items()}
    for k, v in out["inputs"].items():
        if v.upper() in outputs:
            raise IllegalName(f"{at}{label(f'inputs.{k}')} = {v!r} is also {outputs[v.upper()]}; an input needs a "
                              "signal of its own")
    if towed:
        group = identifier(controller["tow_outputs"], target, tows_key)
        if group.upper() in {v.upper() for v in out["signals"].values()}:
            raise IllegalName(f"{tows_key} = {group!r} is also one of {label('signals')}; each output its own")
        out["tow_outputs"] = group
    heater_key = f"{at}[heater] output"
    if "heater" in out:
        others = dict(outputs)
        tows_output = controller.get("tow_outputs")
        if isinstance(tows_output, str):
            others[tows_output.upper()] = label("tow_outputs")
        if out["heater"].upper() in others:
            raise IllegalName(f"{heater_key} = {out['heater']!r} is also {others[out['heater'].upper()]}; each "
                              "output its own")
    others = {str(controller.get("tow_outputs", "")).upper(): label("tow_outputs")}
    if "heater" in out:
        others[out["heater"].upper()] = "[heater] output"
    for k, v in out["inputs"].items():
        if v.upper() in others:
            raise IllegalName(f"{at}{label(f'inputs.{k}')} = {v!r} is also {others[v.upper()]}; an input needs a "
                              "signal of its own")
    printed = [(f"{at}{label(f'signals.{k}')}", v) for k, v in out["signals"].items()] + [
        (f"{at}{label(f'inputs.{k}')}", v) for k, v in out["inputs"].items()]
    for key, value in printed + ([(heater_key, out["heater"])] if "heater" in out else []):
        if value.upper() == program.upper() or re.fullmatch(rf"{re.escape(program)}_\d+(_run)?", value, re.I):
            raise IllegalName(f"{key} = {value!r} is the name of the program's module or routine")
    out["unit"] = identifier(controller.get("unit", "STN1"), target, f"{at}{label('unit')}")
    if getattr(cell, "track", None) is not None:
        out["track_unit"] = identifier(controller.get("track_unit", TRACK_UNIT), target, f"{at}{label('track_unit')}")
        if out["track_unit"].upper() == out["unit"].upper():
            raise IllegalName(f"{at}{label('track_unit')} = {out['track_unit']!r} is also {label('unit')} "
                              "(the positioner's): the track is a mechanical unit of its own")
    return out


def _heater(cell, target: str, key: str) -> int | str | None:
    """The heater's analog output as the target prints it (None without a [heater]): [heater] output is in the
    language of the cell's [controller] vendor, and a message posting another language says so."""
    heater = getattr(cell, "heater", None)
    if heater is None:
        return None
    try:
        if target != "krl":
            return identifier(heater.output, target, key)
        lo, hi = KRL_ANALOG_OUTPUTS
        if isinstance(heater.output, bool) or not isinstance(heater.output, int) or not lo <= heater.output <= hi:
            raise IllegalName(f"{key} = {heater.output!r}: a KRL analog output number ({lo}..{hi}) is needed")
        if not 0 < heater.at_layup_speed <= 1.0:
            raise IllegalName(f"{key[:-len(' output')]} at_layup_speed = {heater.at_layup_speed:g}: a KRL analog "
                              "output takes -1.0 .. 1.0 ($ANOUT)")
    except IllegalName as exc:
        vendor = str(cell.controller.get("vendor", "")).lower()
        if VENDOR_LANGUAGES.get(vendor, target) == target:
            raise
        raise IllegalName(f"{exc} ([heater] output is in the language of [controller] vendor = {vendor!r}; a "
                          f"{target.upper()} program of this cell needs a heater output of that language)") from None
    return heater.output


def _flat_inputs(inputs: dict) -> dict:
    """[controller] inputs with a per-drive ``positioner_ready = { E1 = .., T1 = .. }`` as keys
    ``positioner_ready.E1``, ``positioner_ready.T1``."""
    out = {}
    for key, value in inputs.items():
        if isinstance(value, dict):
            out.update({f"{key}.{axis}": v for axis, v in value.items()})
        else:
            out[key] = value
    return out


def _ready(inputs: dict, own: tuple[str, ...]) -> dict:
    """{axis on its own drive: its positioner_ready input}, in the cell's order: the one input of a cell with
    one such axis, or each drive's of ``positioner_ready.<axis>``."""
    if "positioner_ready" in inputs:
        return {own[0] if own else "E1": inputs["positioner_ready"]}
    return {a: inputs[f"positioner_ready.{a}"] for a in own if f"positioner_ready.{a}" in inputs}
