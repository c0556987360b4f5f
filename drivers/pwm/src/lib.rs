//! placeholder while the doctor builds
