"""Virtual tests on the one engine: three-point bend, uniaxial compression, single-grit shear."""
