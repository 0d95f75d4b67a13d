//! The render core: no Inventor names, no I/O.
