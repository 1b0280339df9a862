"""Skills as Riemannian GMMs on R^3 x S^3: S^3 maths, EM, GMR, skill files, fitting from
demonstrations, and the bounded refinement rule (the vector a refiner changes)."""
