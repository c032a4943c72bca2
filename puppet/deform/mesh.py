"""Lattices applied to a mesh's bind pose on the CPU, before skinning.

Each lattice's box is fixed in the bind pose (it rides on its joint because the
vertices inside it are then skinned as before), so each vertex's (s, t, u) and
its Bernstein weights are computed once; a new amount costs one
``(n_inside, K) @ (K, 3)`` product per lattice, plus three for the normals.

Normals are carried through the lattice's Jacobian J (a normal maps by
J^-T, up to length), using cofactors instead of an inverse. Overlapping
lattices add their displacements and apply their normal maps one after the
other: exact for disjoint boxes, an approximation where boxes overlap.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from puppet.deform.config import DeformSection, DeformSpec
from puppet.deform.lattice import Lattice, preset_local


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of ``(n, 3)`` arrays (np.cross costs 4× this on small arrays)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


@dataclass
class _Bound:
    """One lattice and the vertices inside it, with their precomputed weights."""

    spec: DeformSpec
    lattice: Lattice
    index: np.ndarray  # vertex indices inside the box
    basis: np.ndarray  # (n_inside, K)
    dbasis: tuple[np.ndarray, np.ndarray, np.ndarray]  # ∂/∂s, ∂/∂t, ∂/∂u, each (n_inside, K)


class MeshDeformer:
    """Deforms bind-pose positions and normals by every lattice of a ``[[deform]]`` section."""

    def __init__(
        self,
        positions: np.ndarray,
        normals: np.ndarray,
        section: DeformSection,
        rest_world: np.ndarray,
        joint_index: dict[str, int],
    ) -> None:
        self.positions = np.asarray(positions, dtype=float)
        self.normals = np.asarray(normals, dtype=float)
        self.specs = section.lattices
        self.targets = tuple(spec.target for spec in self.specs)
        self.bound: list[_Bound] = []
        for spec in self.specs:
            lattice = spec.lattice(rest_world[joint_index[spec.joint]])
            stu = lattice.local(self.positions)
            index = np.flatnonzero(lattice.inside(stu))
            inner = stu[index]
            self.bound.append(
                _Bound(
                    spec,
                    lattice,
                    index,
                    lattice.basis(inner),
                    lattice.basis_derivatives(inner),
                )
            )
        self.rest_amounts = np.array([spec.rest_amount for spec in self.specs])

    @property
    def n_deformed(self) -> int:
        """Vertices inside at least one lattice."""
        if not self.bound:
            return 0
        return len(np.unique(np.concatenate([b.index for b in self.bound])))

    def apply(self, amounts: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deformed ``(positions, normals)`` (float32) for one amount per lattice."""
        pos = self.positions.copy()
        nrm = self.normals.copy()
        for b, amount in zip(self.bound, amounts):
            if len(b.index) == 0:
                continue
            spec = b.spec
            local = preset_local(
                b.lattice, spec.preset, float(amount), spec.axis_index, spec.anchor
            )
            control = b.lattice.to_world(local).reshape(-1, 3)
            pos[b.index] += b.basis @ control - self.positions[b.index]
            # Columns of the parametric Jacobian: ∂X/∂s, ∂X/∂t, ∂X/∂u.
            ja, jb, jc = (d @ control for d in b.dbasis)
            # A normal maps by J⁻ᵀ with J = Jp M⁻¹ (M: the edges as columns), so by
            # Jp⁻ᵀ (Mᵀ n); Jp⁻ᵀ ∝ its cofactor matrix, columns jb×jc, jc×ja, ja×jb.
            v = nrm[b.index] @ b.lattice.edges.T
            bc = _cross(jb, jc)
            n = bc * v[:, :1] + _cross(jc, ja) * v[:, 1:2] + _cross(ja, jb) * v[:, 2:]
            det = np.einsum("ij,ij->i", ja, bc)
            n *= np.sign(det)[:, None]  # an inverted lattice would flip the normals
            nrm[b.index] = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        return pos.astype(np.float32), nrm.astype(np.float32)

    def slots(self, names: Sequence[str]) -> np.ndarray:
        """Where each lattice's amount sits among a tick's target names (−1: not bound)."""
        where = {name: i for i, name in enumerate(names)}
        return np.array([where.get(t, -1) for t in self.targets], dtype=np.intp)

    def amounts(self, values: np.ndarray | None, slots: np.ndarray) -> np.ndarray:
        """Each lattice's amount from a tick's targets; unbound (or non-finite) ones rest."""
        out = self.rest_amounts.copy()
        if values is None:
            return out
        ok = (slots >= 0) & (slots < len(values))
        picked = values[slots[ok]]
        out[ok] = np.where(np.isfinite(picked), picked, out[ok])
        return out
