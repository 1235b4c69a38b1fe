"""FE continuum kernel of the passive spine: hex8 / wedge6 total-Lagrangian hyperelastic solids.

Public API (SI units throughout; details and derivations in docs/fe.md)::

    # materials (frozen dataclasses, Pa)                       sim.fe.materials
    Yeoh(C1, C2, C3, K)              W = Σ C_i (Ī1-3)^i + K/2 (J-1)²          (NP, LSSBase.java l. 1456-1469)
    MooneyRivlin(C10, C01, K)        W = C10(Ī1-3) + C01(Ī2-3) + K/2 (J-1)²   (AN, LSSBase.java l. 1471-1484)
    NeoHookean(mu, lam)              W = μ/2(I1-3) - μ lnJ + λ/2 (lnJ)²        (facets, LSSBase.java l. 1379-1447)
    NeoHookean.from_E_nu(E, nu)
    NP = Yeoh(0.2e6, 0.2e6, 6.0e6, 1.8e8); AN = MooneyRivlin(0.18e6, 0.045e6, 2.25e6)
    FACET = NeoHookean.from_E_nu(3.5e6, 0.4)   # μ = 1.25 MPa, λ = 5 MPa

    # model (frozen, built once)                               sim.fe.assembly
    prepare(X (n,3) m, conn (ne,k) 0-based, cell_type "hex8"|"wedge6", material_index (ne,),
            materials tuple, *, element_ids=None, source=None,
            volumetric="mean_dilatation"|"gauss") -> SolidModel
        raises preprocessing.core.errors.LSSInputError naming the element (file id if element_ids given)
        for out-of-range / repeated nodes and det(dX/dξ) <= 0 at any Gauss point.
    SolidModel: X, conn, cell_type, material_index, materials, element_ids, volumetric, ref,
        dNdX (ne,ng,k,3), wdetJ0 (ne,ng) m³, V0 (ne,) m³, bulk (ne,) Pa, edofs (ne,3k),
        csr_indptr, csr_indices (pattern of the 3n×3n K), assembly_op + upper/lower_slots (element
        matrix entries -> CSR data in one sparse mat-vec), node_valence; n_nodes, n_elements, n_dofs, nnz; dofs(nodes) -> dof numbers 3*node+c.

    evaluate(model, x (n,3) m, tangent=True, *, executor=None, block=None) -> SolidResult
    SolidResult: energy J; f_int (3n,) N (= dW/dx, internal force; dof 3*node+c);
        K csr_matrix (3n,3n) N/m (= df/dx, symmetric) or None; J_bar (ne,) = V_e/V0_e;
        pressure (ne,) Pa, tension positive (mean dilatation: p_e = K(J̄_e-1); K = 0 materials: volume
        average of tr σ/3); min_detF; inverted (m,) element indices with det F <= 0 at a Gauss point
        (then energy = inf, f_int = NaN, K = None); detF (ne,ng); sigma_m_gp (ne,ng) Pa; ok.

    nodal_pressure(model, result, nodes=None, elements=None) -> (n,) Pa, -σ_m node-averaged
        (compression +) over all or the selected elements; IDP (LSSBase.java at tag V1.1, IDP and facet-force probes) =
        nodal_pressure(model, result, nodes=disc.np_nodes, elements=disc.region == 0).mean()
    cauchy_stress(model, x) -> (ne, ng, 3, 3) Pa (σ = σ_dev + p_e I with mean dilatation)
    lumped_mass(model, density per material or element [kg/m³], scheme="rowsum"|"equal") -> (n,) kg
    write_vtu(path, model, x=None, point_data=None, cell_data=None) -> Path   (sim.fe.export)

Node order of the cells follows the ANSYS ``.elem`` files (see sim.fe.elements). Benchmark:
``python -m sim.benchmarks.fe``.
"""
from sim.fe.assembly import SolidModel, SolidResult, cauchy_stress, evaluate, lumped_mass, nodal_pressure, prepare
from sim.fe.elements import HEX8, REFERENCE_ELEMENTS, WEDGE6, ReferenceElement
from sim.fe.export import write_vtu
from sim.fe.materials import AN, FACET, NP, Material, MooneyRivlin, NeoHookean, Yeoh

__all__ = ["AN", "FACET", "HEX8", "NP", "REFERENCE_ELEMENTS", "WEDGE6", "Material", "MooneyRivlin",
           "NeoHookean", "ReferenceElement", "SolidModel", "SolidResult", "Yeoh", "cauchy_stress", "evaluate",
           "lumped_mass", "nodal_pressure", "prepare", "write_vtu"]
