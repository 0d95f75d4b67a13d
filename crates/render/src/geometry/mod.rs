//! The primitives' ray tests: analytic shapes in their object space (`shapes`) and the
//! watertight triangle test with the triangle packets stored in mesh leaves (`triangle`).

pub(crate) mod shapes;
pub(crate) mod triangle;
