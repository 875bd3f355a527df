"""The names a model file may give, as the generated C sees them.

A model's name prefixes every C identifier it generates (``<name>_dynamics``, ``<NAME>_NX``, the
header ``<name>.h`` and its guard ``<NAME>_H``); a state's or an input's name appears in a macro
upper-cased (``<NAME>_X_<STATE>``, ``<NAME>_U_<INPUT>``). These rules keep those identifiers
clear of C's reserved identifiers, of the C library's headers the generated code and the
firmware harness include, and of each other. The Python reference does not care what things
are called (:func:`modelgen.dynamics.numeric.lambdify`).
"""

from __future__ import annotations

from collections.abc import Iterable

C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if "
    "inline int long register restrict return short signed sizeof static struct switch typedef "
    "union unsigned void volatile while _Bool _Complex _Imaginary".split()
)

#: headers a model may not be named after: its ``<name>.h`` would stand for them in an include
#: path (the C standard's headers and the firmware harness's, ``firmware_sim/``)
HEADERS = frozenset(
    "assert complex ctype errno fenv float inttypes iso646 limits locale math setjmp signal "
    "stdalign stdarg stdatomic stdbool stddef stdint stdio stdlib stdnoreturn string tgmath "
    "threads time uchar wchar wctype board hal fw_glue fw_replay_data".split()
)

#: macros of the headers the generated C and the firmware harness include, by header: a model
#: whose upper-case name followed by ``_`` begins one of them (``m``: ``M_PI``) would define its
#: own macros in that header's name space
FOREIGN_MACROS = {
    "<math.h>": "M_PI M_E FP_NAN FP_FAST_FMA HUGE_VAL MATH_ERRNO",
    "<stdint.h>": (
        "INT8_MAX INT16_MAX INT32_MAX INT64_MAX UINT8_MAX UINT16_MAX UINT32_MAX UINT64_MAX "
        "INT_LEAST8_MAX INT_LEAST16_MAX INT_LEAST32_MAX INT_LEAST64_MAX "
        "UINT_LEAST8_MAX UINT_LEAST16_MAX UINT_LEAST32_MAX UINT_LEAST64_MAX "
        "INT_FAST8_MAX INT_FAST16_MAX INT_FAST32_MAX INT_FAST64_MAX "
        "UINT_FAST8_MAX UINT_FAST16_MAX UINT_FAST32_MAX UINT_FAST64_MAX "
        "INTPTR_MAX UINTPTR_MAX INTMAX_MAX UINTMAX_MAX PTRDIFF_MAX SIG_ATOMIC_MAX SIZE_MAX "
        "WCHAR_MAX WINT_MAX"
    ),
    "<float.h>": "FLT_MAX DBL_MAX LDBL_MAX DECIMAL_DIG",
    "<stdio.h>": "FILENAME_MAX FOPEN_MAX L_tmpnam SEEK_SET TMP_MAX",
    "the firmware harness": "MODEL_NX FW_GLUE_H FW_HAL_H SIM_TICKS BOARD_H",
}


def reserved_problem(name: str) -> str | None:
    """Why C reserves the declared ``name``, or None: a double underscore or an underscore and a
    capital letter at its start (``__m``, ``_M``), reserved for any use."""
    if name.startswith("__") or (name.startswith("_") and name[1:2].isupper()):
        return (
            f"'{name}' begins with a double underscore or an underscore and a capital letter: "
            "C reserves such identifiers"
        )
    return None


#: target names CMake reserves (its own targets, any generator), lower-cased: the generated
#: CMakeLists.txt declares a library named after the model
CMAKE_RESERVED = frozenset(
    "all all_build clean edit_cache help install list_install_components package "
    "package_source preinstall rebuild_cache run_tests test zero_check".split()
)


def model_name_problem(name: str) -> str | None:
    """Why ``name`` cannot prefix the generated C, or None when it can.

    Parameters
    ----------
    name : str
        The model's ``name`` (already a C identifier).

    Returns
    -------
    str or None
        The reason: a C keyword, a reserved identifier, the name of a header it would stand
        for, or a prefix of a macro of a header the generated C includes.
    """
    if name in C_KEYWORDS:
        return f"'{name}' is a C keyword"
    if name.startswith("_"):
        return (
            f"'{name}' begins with an underscore: C reserves such file-scope identifiers "
            f"({name}_dynamics), and its header guard {name.upper()}_H would be the C library's"
        )
    if name.lower() in CMAKE_RESERVED:
        return (
            f"'{name}' is a target name CMake reserves: the generated CMakeLists.txt's "
            "library could not be declared"
        )
    if name in HEADERS:
        return (
            f"its header '{name}.h' would stand for the C library's or the firmware "
            f"harness's {name}.h in an include path"
        )
    prefix = name.upper() + "_"
    for header, macros in FOREIGN_MACROS.items():
        hit = next((m for m in macros.split() if m.startswith(prefix)), None)
        if hit is not None:
            return (
                f"the generated macros {prefix}... would share the name space of {header}'s {hit}"
            )
    return None


def macro_clash(entries: Iterable[tuple[str, str]], prefix: str) -> tuple[str, str] | None:
    """(key, message) for the first of ``entries`` (key, name) whose macro ``prefix + NAME``
    an earlier entry already gives, else None. States and inputs are upper-cased into macros
    (``<NAME>_X_A``), so ``a`` and ``A`` would define one macro twice."""
    seen: dict[str, tuple[str, str]] = {}
    for key, name in entries:
        macro = prefix + name.upper()
        if macro in seen:
            other, other_key = seen[macro]
            return key, f"'{name}' and '{other}' ({other_key}) would both be the C macro {macro}"
        seen[macro] = (name, key)
    return None
