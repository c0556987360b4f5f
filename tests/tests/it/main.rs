//! Kestrel's integration tests, in one binary (one link of the whole graph): the
//! paper's cases, the golden state hashes, the options beyond the paper, the Foxglove
//! layout, the allocation-free step functions and the length of every function.

mod beyond_paper;
mod docs;
mod foxglove_layout;
mod function_length;
mod golden_hashes;
mod head_to_head;
mod no_alloc;
mod paper_cases;
