"""The rotor's modal model (SPEC §1)."""
from fncf_exu.fem.modal import Material, free_free_modes

def rotor_modal_model(n_modes=50, geometry=None, material=None, cache_dir=None):
    """Modal model of the default (SPEC §1) rotor mesh."""
    from fncf_exu.rotor.mesher import RotorGeometry, rotor_mesh
    mesh = rotor_mesh(geometry if geometry is not None else RotorGeometry())
    return free_free_modes(mesh, material if material is not None else Material(),
                           n_modes=n_modes, cache_dir=cache_dir)
