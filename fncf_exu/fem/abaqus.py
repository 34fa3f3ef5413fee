"""Abaqus input through Exudyn's ``FEMinterface``, with typed errors naming the file.

Exudyn's readers raise bare ValueErrors (or index/decoding errors) on foreign files; this wraps
the same calls (``ImportFromAbaqusInputFile``, ``ReadMassMatrixFromAbaqus``,
``ReadStiffnessMatrixFromAbaqus``) and checks what they produced.
"""
from pathlib import Path

import numpy as np

from fncf_exu.errors import FEModelError, MeshError


def _check_inp(path):
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise MeshError(f"Abaqus input file {str(path)!r} does not exist") from None
    except (UnicodeDecodeError, OSError) as exc:
        raise MeshError(f"{str(path)!r} is not an Abaqus input file (not readable as text: {exc})") from exc
    keywords = {line.split(",")[0].strip().lower() for line in text.splitlines() if line.startswith("*")}
    missing = [k for k in ("*node", "*element") if k not in keywords]
    if missing:
        raise MeshError(f"{str(path)!r} is not an Abaqus input file: no {', '.join(missing)} keyword "
                        f"(found {sorted(keywords)[:6]})")


def _check_mtx(path, n_coordinates, what):
    try:
        data = np.loadtxt(path, ndmin=2)
    except FileNotFoundError:
        raise FEModelError(f"{what} matrix file {str(path)!r} does not exist") from None
    except (ValueError, UnicodeDecodeError, OSError) as exc:
        raise FEModelError(f"{str(path)!r} is not an Abaqus coordinate-format matrix "
                           f"(rows 'i j value'): {exc}") from exc
    if data.shape[1] != 3 or data.shape[0] < 1:
        raise FEModelError(f"{str(path)!r}: expected rows 'i j value', got shape {data.shape}")
    ij = data[:, :2]
    if np.any(ij != np.round(ij)) or ij.min() < 1:
        raise FEModelError(f"{str(path)!r}: indices must be integers >= 1, got e.g. "
                           f"{ij[np.any((ij != np.round(ij)) | (ij < 1), axis=1)][0].tolist()}")
    if ij.max() > n_coordinates:
        raise FEModelError(f"{str(path)!r}: index {int(ij.max())} exceeds the mesh's "
                           f"{n_coordinates} coordinates")


def read_abaqus_fem(inp_path, mass_path=None, stiffness_path=None, type_name="Instance", name="Part-1"):
    """``FEMinterface`` with the mesh of ``inp_path`` and, if given, the Abaqus mass/stiffness matrices.

    ``type_name`` and ``name`` are those of ``ImportFromAbaqusInputFile`` ('Instance' for an
    assembly, 'Part' for a part). Raises MeshError (input file) or FEModelError (matrices).
    """
    from exudyn.FEM import FEMinterface
    inp_path = Path(inp_path)
    _check_inp(inp_path)
    fem = FEMinterface()
    try:
        fem.ImportFromAbaqusInputFile(str(inp_path), typeName=type_name, name=name)
    except (ValueError, IndexError, KeyError) as exc:
        raise MeshError(f"cannot import Abaqus input {str(inp_path)!r}: {exc}") from exc
    n_coordinates = fem.NumberOfCoordinates()
    for path, reader, what in ((mass_path, fem.ReadMassMatrixFromAbaqus, "mass"),
                               (stiffness_path, fem.ReadStiffnessMatrixFromAbaqus, "stiffness")):
        if path is not None:
            _check_mtx(Path(path), n_coordinates, what)
            reader(str(path))
    return fem
