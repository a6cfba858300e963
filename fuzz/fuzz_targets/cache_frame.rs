//! Cache frame readers (`read_glb_frame`, `read_ply_frame`): what `wisp preview`
//! and the tests read back. The first byte picks the reader.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((first, rest)) = data.split_first() else {
        return;
    };
    let frame = if first % 2 == 0 {
        wisp_export::read_glb_frame(&wisp_fuzz::write_scratch("glb", rest))
    } else {
        wisp_export::read_ply_frame(&wisp_fuzz::write_scratch("ply", rest))
    };
    if let Ok(f) = frame {
        let n = f.positions.len();
        if let Some(ids) = &f.ids {
            assert_eq!(ids.len(), n, "id count differs from the point count");
        }
    }
});
