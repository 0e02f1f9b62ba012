//! docksim library
