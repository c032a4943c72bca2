"""Free-form deformation lattices: squash-and-stretch and bulges driven like any target."""
