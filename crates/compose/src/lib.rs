//! Composition of KNAF policies with density-based conflict resolution (Algorithm 2 of the
//! paper). Not built yet: this crate is a placeholder that fixes its place in the layering
//! (`rkhs` <- `knaf` <- `compose`); issue 5 builds it.
#![warn(missing_docs)]
