//! Kestrel's integration tests, in one binary (one link of the whole graph): the
//! paper's cases, the golden state hashes, the options beyond the paper, the Foxglove
//! layout and the allocation-free step functions.

mod beyond_paper;
mod docs;
mod foxglove_layout;
mod golden_hashes;
mod no_alloc;
mod paper_cases;
