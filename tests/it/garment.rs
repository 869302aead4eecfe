//! Garment databases: writer/reader round trips, corruption, random
//! mutations, the transfer view from the mapping, and ingest from
//! synthetic capture folders drawn here.

use std::path::{Path, PathBuf};

use fitmirror::garment::format::{HEADER_LEN, SECTION_ENTRY_LEN, SectionEntry};
use fitmirror::garment::{
    DbError, FrameMeta, GarmentDb, GarmentMeta, GarmentWriter, Matte, OpenOptions, Preload,
    WriteOptions,
};
use fitmirror::imaging::RgbaImage;
use fitmirror::skeleton::{Intrinsics, JOINT_COUNT, Track};
use fitmirror::transfer::{POSE_DIM, pose_vector};

use crate::util::tempdir;

#[path = "garment_synth.rs"]
pub(super) mod synth;

pub(super) fn meta(name: &str) -> GarmentMeta {
    GarmentMeta {
        name: name.into(),
        display_name: format!("Garment {name}"),
        intrinsics: Intrinsics::default(),
        matte: Matte::Blue,
        created_unix_s: 1_700_000_000,
    }
}

/// A deterministic premultiplied crop for frame `i`.
pub(super) fn crop_for(i: usize) -> RgbaImage {
    let (w, h) = (7 + (i as u32 * 5) % 23, 5 + (i as u32 * 3) % 17);
    let mut img = RgbaImage::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let a = ((x * 37 + y * 11 + i as u32 * 7) % 256) as u8;
            let c = |v: u32| ((v % 256) * a as u32 / 255) as u8;
            img.set_pixel(x, y, [c(x * 9 + i as u32), c(y * 13), c(x + y), a]);
        }
    }
    img
}

pub(super) struct Written {
    pub(super) path: PathBuf,
    pub(super) track: Track,
    pub(super) crops: Vec<RgbaImage>,
    pub(super) origins: Vec<[i32; 2]>,
}

/// Writes a small database directly (no keying): `n` frames in clips of 4.
pub(super) fn write_small(dir: &Path, n: usize, pca_dims: u32) -> Written {
    let path = dir.join("small.garment");
    let mut w = GarmentWriter::create(&path, meta("small"), WriteOptions { pca_dims }, n as u32)
        .expect("create");
    let mut track = Track::default();
    let mut crops = Vec::new();
    let mut origins = Vec::new();
    let k = Intrinsics::default();
    for i in 0..n {
        let s = synth::skeleton_at(i);
        let mut j2 = [[0f32; 2]; JOINT_COUNT];
        for (o, p) in j2.iter_mut().zip(&s.joints) {
            *o = k.project(*p).unwrap_or([0.0, 0.0]);
        }
        let crop = crop_for(i);
        let origin = [(i as i32 * 17) % 500, (i as i32 * 29) % 400];
        let clip = (i / 4) as u32;
        w.push(
            &FrameMeta {
                clip,
                index_in_clip: (i % 4) as u32,
                skeleton: s,
                joints_2d: j2,
                origin,
                source_frame: i as u32,
            },
            crop.view(),
        )
        .expect("push");
        track.push(clip, s);
        crops.push(crop);
        origins.push(origin);
    }
    w.finish().expect("finish");
    Written {
        path,
        track,
        crops,
        origins,
    }
}

pub(super) fn open(p: &Path) -> Result<GarmentDb, DbError> {
    GarmentDb::open(p, &OpenOptions::default())
}

#[test]
fn writer_reader_round_trip_and_view_from_mapping() {
    let dir = tempdir();
    let w = write_small(dir.path(), 10, 4);
    let db = open(&w.path).expect("open");
    assert_eq!(db.len(), 10);
    assert_eq!(db.name(), "small");
    assert_eq!(db.display_name(), "Garment small");
    assert_eq!(db.clip_count(), 3);
    assert_eq!(db.intrinsics(), Intrinsics::default());
    assert_eq!(db.matte(), Matte::Blue);
    assert_ne!(db.id(), 0);
    let view = db.view();
    assert_eq!(view.len(), 10);
    // The view borrows the mapping and equals the features computed from the track.
    let mut pv = [0f32; POSE_DIM];
    for (i, s) in w.track.frames.iter().enumerate() {
        pose_vector(s, &mut pv);
        assert_eq!(view.pose_of(i), &pv[..], "frame {i}");
        assert_eq!(view.clip[i], w.track.clips[i]);
        assert_eq!(view.index_in_clip[i], (i % 4) as u32);
    }
    assert_eq!(db.verified_frames(), 0, "open must not check pixels");
    for i in 0..10u32 {
        let f = db.frame(i).expect("frame");
        let c = &w.crops[i as usize];
        assert_eq!((f.pixels.width, f.pixels.height), (c.width, c.height));
        assert_eq!(f.pixels.data, &c.data[..]);
        assert_eq!(f.origin, w.origins[i as usize]);
        assert_eq!(f.skeleton, w.track.frames[i as usize]);
        assert_eq!(f.clip, w.track.clips[i as usize]);
    }
    assert_eq!(db.verified_frames(), 10);
    let pca = db.pca().expect("pca payload");
    assert_eq!((pca.dim_in, pca.dim_out), (POSE_DIM, 4));
    db.verify().expect("verify");
    assert!(matches!(
        db.frame(10),
        Err(DbError::FrameOutOfRange { frame: 10, .. })
    ));
    // Residency and hints run; after preloading everything, all of it is resident.
    db.advise(&[0, 3, 9, 1000]);
    db.preload(Preload::Features).unwrap();
    assert!(db.resident_bytes().unwrap() >= db.feature_bytes());
    db.preload(Preload::All).unwrap();
    let res = db.resident_bytes().unwrap();
    assert!(res > 0 && res <= db.file_len(), "{res}");

    let w0 = write_small(dir.path(), 3, 0);
    let opts = OpenOptions {
        preload: Preload::Features,
        check_pixels: false,
        copy_dir: None,
    };
    let db0 = GarmentDb::open(&w0.path, &opts).unwrap();
    assert!(db0.pca().is_none());
    db0.frame(2).unwrap();
    assert_eq!(
        db0.verified_frames(),
        0,
        "check_pixels = false skips the checksum"
    );
}

#[test]
fn frames_sharing_pixels_read_back_and_verify() {
    let dir = tempdir();
    let path = dir.path().join("shared.garment");
    let mut w = GarmentWriter::create(&path, meta("shared"), WriteOptions { pca_dims: 0 }, 8)
        .expect("create");
    let k = Intrinsics::default();
    let crops = [crop_for(0), crop_for(1)];
    for i in 0..8usize {
        let s = synth::skeleton_at(i);
        let mut j2 = [[0f32; 2]; JOINT_COUNT];
        for (o, p) in j2.iter_mut().zip(&s.joints) {
            *o = k.project(*p).unwrap_or([0.0, 0.0]);
        }
        let f = FrameMeta {
            clip: 0,
            index_in_clip: i as u32,
            skeleton: s,
            joints_2d: j2,
            origin: [i as i32 * 3, i as i32 * 2],
            source_frame: i as u32,
        };
        if i < 2 {
            w.push(&f, crops[i % 2].view()).expect("push");
        } else {
            w.push_sharing(&f, i % 2).expect("push_sharing");
        }
    }
    // A frame not written yet cannot be shared.
    let f = FrameMeta {
        clip: 0,
        index_in_clip: 8,
        skeleton: synth::skeleton_at(8),
        joints_2d: [[0.0; 2]; JOINT_COUNT],
        origin: [0, 0],
        source_frame: 8,
    };
    let err = w.push_sharing(&f, 20).unwrap_err().to_string();
    assert!(err.contains("frame 20"), "{err}");
    let sum = w.finish().expect("finish");
    let db = open(&path).expect("open");
    assert_eq!(db.len(), 8);
    for i in 0..8u32 {
        let fr = db.frame(i).expect("frame");
        let c = &crops[i as usize % 2];
        assert_eq!((fr.pixels.width, fr.pixels.height), (c.width, c.height));
        assert_eq!(fr.pixels.data, &c.data[..], "frame {i}");
        assert_eq!(fr.origin, [i as i32 * 3, i as i32 * 2]);
    }
    db.verify().expect("verify");
    // Only the two distinct crops are stored.
    let one = |c: &RgbaImage| (c.data.len() as u64).div_ceil(4096) * 4096;
    assert!(
        db.file_len() < 3 * 4096 + one(&crops[0]) + one(&crops[1]) + 64 * 1024,
        "{sum:?}"
    );
}

/// Returns the section entries of a file.
pub(super) fn sections(bytes: &[u8]) -> Vec<SectionEntry> {
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    (0..n)
        .map(|i| SectionEntry::decode(&bytes[HEADER_LEN + i * SECTION_ENTRY_LEN..]))
        .collect()
}

pub(super) fn section_of(bytes: &[u8], kind: u32) -> SectionEntry {
    sections(bytes)
        .into_iter()
        .find(|e| e.kind == kind)
        .unwrap()
}

pub(super) fn with_bytes(src: &Path, dst: &Path, f: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let mut b = std::fs::read(src).unwrap();
    f(&mut b);
    std::fs::write(dst, &b).unwrap();
    dst.to_path_buf()
}

#[test]
fn corruption_gives_typed_errors() {
    let dir = tempdir();
    let w = write_small(dir.path(), 8, 4);
    let d = dir.path();
    let p = with_bytes(&w.path, &d.join("hdr.garment"), |b| b[40] ^= 1);
    assert!(matches!(open(&p), Err(DbError::HeaderChecksum { .. })));
    let p = with_bytes(&w.path, &d.join("tab.garment"), |b| {
        b[HEADER_LEN + 9] ^= 0x10
    });
    assert!(matches!(
        open(&p),
        Err(DbError::SectionTableChecksum { .. })
    ));
    let p = with_bytes(&w.path, &d.join("feat.garment"), |b| {
        let e = section_of(b, 2);
        b[e.offset as usize + 100] ^= 0x80;
    });
    match open(&p) {
        Err(DbError::SectionChecksum { section, .. }) => assert_eq!(section, "pose"),
        other => panic!("{other:?}"),
    }
    let p = with_bytes(&w.path, &d.join("rec.garment"), |b| {
        let e = section_of(b, 1);
        b[e.offset as usize + 512 * 3 + 20] ^= 0x01;
    });
    match open(&p) {
        Err(DbError::SectionChecksum { section, .. }) => assert_eq!(section, "frames"),
        other => panic!("{other:?}"),
    }
    // A frame's pixels: open succeeds (no pixel reads); that frame fails at first use.
    let p = with_bytes(&w.path, &d.join("px.garment"), |b| {
        let e = section_of(b, 5);
        let frames = section_of(b, 1);
        let rec = &b[frames.offset as usize + 512 * 5..];
        let off = u64::from_le_bytes(rec[32..40].try_into().unwrap());
        b[(e.offset + off) as usize + 3] ^= 0xff;
    });
    let db = open(&p).expect("pixel damage is not seen at open");
    assert!(db.frame(4).is_ok());
    assert!(matches!(
        db.frame(5),
        Err(DbError::PixelChecksum { frame: 5, .. })
    ));
    assert!(matches!(
        db.frame(5),
        Err(DbError::PixelChecksum { frame: 5, .. })
    ));
    let e = db.verify().unwrap_err();
    assert_eq!(e.frame(), Some(5));
    assert!(e.to_string().contains("frame 5"), "{e}");
    // Truncation, wrong magic, future version, trailing bytes.
    let p = with_bytes(&w.path, &d.join("trunc.garment"), |b| {
        b.truncate(b.len() - 4096)
    });
    assert!(matches!(open(&p), Err(DbError::Truncated { .. })));
    let p = with_bytes(&w.path, &d.join("tiny.garment"), |b| b.truncate(100));
    assert!(matches!(open(&p), Err(DbError::TooSmall { .. })));
    let p = with_bytes(&w.path, &d.join("magic.garment"), |b| b[0] = b'X');
    assert!(matches!(open(&p), Err(DbError::BadMagic { .. })));
    let p = d.join("png.garment");
    std::fs::write(&p, b"\x89PNG\r\n\x1a\n").unwrap();
    assert!(matches!(open(&p), Err(DbError::BadMagic { .. })));
    let p = with_bytes(&w.path, &d.join("ver.garment"), |b| b[8] = 2);
    match open(&p) {
        Err(DbError::FutureVersion { version: 2, .. }) => {}
        other => panic!("{other:?}"),
    }
    let p = with_bytes(&w.path, &d.join("trail.garment"), |b| b.push(0));
    assert!(matches!(open(&p), Err(DbError::TrailingBytes { .. })));
    let msg = open(&d.join("absent.garment")).unwrap_err().to_string();
    assert!(
        msg.contains("absent.garment") && msg.contains("open"),
        "{msg}"
    );
}

/// Every frame of `db` is what was written, and the whole file verifies.
pub(super) fn assert_serves(db: &GarmentDb, w: &Written) {
    for (i, crop) in w.crops.iter().enumerate() {
        let f = db.frame(i as u32).expect("frame");
        assert_eq!(f.pixels.data, &crop.data[..], "frame {i}");
        assert_eq!(f.skeleton, w.track.frames[i], "frame {i}");
    }
    let mut pv = [0f32; POSE_DIM];
    for (i, s) in w.track.frames.iter().enumerate() {
        pose_vector(s, &mut pv);
        assert_eq!(db.view().pose_of(i), &pv[..]);
    }
    db.verify().expect("verify");
}

/// Regression: `cp b.garment a.garment` over an open garment panicked the
/// daemon in the motion search, and `truncate` on it raised SIGBUS. The
/// database serves a private copy: the file on disk changing (rewritten in
/// place, cut to 0 or to one page) changes nothing that is shown.
#[test]
fn garment_rewritten_or_truncated_on_disk_keeps_serving_what_was_validated() {
    let dir = tempdir();
    let cache = tempdir();
    let b_dir = dir.path().join("b");
    std::fs::create_dir(&b_dir).unwrap();
    let other = write_small(&b_dir, 5, 0);
    let no_such_dir = dir.path().join("no-such-dir");
    for copy_dir in [
        Some(no_such_dir.clone()),
        None,
        Some(cache.path().to_path_buf()),
    ] {
        let w = write_small(dir.path(), 8, 2);
        let opts = OpenOptions {
            copy_dir: copy_dir.clone(),
            ..OpenOptions::default()
        };
        let db = GarmentDb::open(&w.path, &opts).unwrap();
        if copy_dir.as_ref() == Some(&no_such_dir) {
            assert_eq!(db.copy_kind(), "memory copy");
        } else if copy_dir.is_some() {
            assert!(
                ["reflinked copy", "file copy"].contains(&db.copy_kind()),
                "{}",
                db.copy_kind()
            );
        }
        db.frame(0).unwrap();
        // In place, as cp does (same inode: O_TRUNC then write).
        std::fs::copy(&other.path, &w.path).unwrap();
        assert_serves(&db, &w);
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(&w.path)
            .unwrap();
        f.set_len(0).unwrap();
        assert_serves(&db, &w);
        f.set_len(4096).unwrap();
        assert_serves(&db, &w);
        db.preload(Preload::All).unwrap();
        db.advise(&[7]);
        assert!(db.resident_bytes().is_ok());
        drop(db);
        // What is on disk now (one page of zeros) is refused as what it is.
        assert!(matches!(open(&w.path), Err(DbError::BadMagic { .. })));
    }
    // The cache folder holds no named copies.
    assert_eq!(std::fs::read_dir(cache.path()).unwrap().count(), 0);
}

/// Regression: a FIFO named `a.garment` blocked open() forever; a symlink
/// to /dev/zero or /dev/urandom was read without limit. Only regular files
/// are opened, and the open cannot block.
#[test]
fn special_files_are_refused_without_reading_or_blocking() {
    let dir = tempdir();
    let fifo = dir.path().join("fifo.garment");
    let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path we own.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let zero = dir.path().join("zero.garment");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    let random = dir.path().join("random.garment");
    std::os::unix::fs::symlink("/dev/urandom", &random).unwrap();
    let folder = dir.path().join("folder.garment");
    std::fs::create_dir(&folder).unwrap();
    for (p, kind) in [
        (&fifo, "a FIFO"),
        (&zero, "a character device"),
        (&random, "a character device"),
        (&folder, "a folder"),
    ] {
        match open(p) {
            Err(e @ DbError::NotRegular { .. }) => {
                let m = e.to_string();
                assert!(m.contains(kind) && m.contains("not a regular file"), "{m}");
            }
            other => panic!("{}: {other:?}", p.display()),
        }
        assert!(matches!(
            fitmirror::garment::evict_from_page_cache(p),
            Err(DbError::NotRegular { .. })
        ));
    }
    // A symlink to a regular garment is fine.
    let w = write_small(dir.path(), 3, 0);
    let link = dir.path().join("link.garment");
    std::os::unix::fs::symlink(&w.path, &link).unwrap();
    assert_serves(&open(&link).unwrap(), &w);
}

/// A header may not make the reader copy more than `MAX_FILE_LEN`: a sparse
/// file with a valid header claiming 8 GiB + 4 KiB is refused after reading
/// one page.
#[test]
fn a_header_claiming_a_huge_file_is_refused_before_copying() {
    use fitmirror::garment::reader::MAX_FILE_LEN;
    let dir = tempdir();
    let w = write_small(dir.path(), 2, 0);
    let huge = MAX_FILE_LEN + 4096;
    let p = with_bytes(&w.path, &dir.path().join("huge.garment"), |b| {
        b[16..24].copy_from_slice(&huge.to_le_bytes());
        let sum = xxhash_rust::xxh3::xxh3_64(&b[..504]);
        b[504..512].copy_from_slice(&sum.to_le_bytes());
    });
    std::fs::OpenOptions::new()
        .write(true)
        .open(&p)
        .unwrap()
        .set_len(huge)
        .unwrap();
    match open(&p) {
        Err(DbError::BadHeader {
            field: "file_len",
            value,
            ..
        }) => assert_eq!(value, huge),
        other => panic!("{other:?}"),
    }
}

/// Regression: the motion search indexed `j - k` with `k` up to the view's
/// `index_in_clip`, which may exceed `j` (files written before the clip
/// rule, when ingest dropped the first captured frames of a clip): index
/// out of bounds, exit 101. Such files are now refused at open, so the view
/// here pairs a valid file's poses with such an index array.
#[test]
fn motion_search_over_clips_starting_past_index_zero_does_not_panic() {
    use fitmirror::transfer::FeatureMode;
    use fitmirror::transfer::search::{CandidateSet, ExactSearch, SimdLevel, eligible_frames};
    let dir = tempdir();
    let path = dir.path().join("gaps.garment");
    let mut w = GarmentWriter::create(&path, meta("gaps"), WriteOptions { pca_dims: 0 }, 6)
        .expect("create");
    let k = Intrinsics::default();
    for i in 0..6usize {
        let s = synth::skeleton_at(i);
        let mut j2 = [[0f32; 2]; JOINT_COUNT];
        for (o, p) in j2.iter_mut().zip(&s.joints) {
            *o = k.project(*p).unwrap_or([0.0, 0.0]);
        }
        w.push(
            &FrameMeta {
                clip: (i / 3) as u32,
                index_in_clip: (i % 3) as u32,
                skeleton: s,
                joints_2d: j2,
                origin: [0, 0],
                source_frame: i as u32,
            },
            crop_for(i).view(),
        )
        .expect("push");
    }
    w.finish().expect("finish");
    let db = open(&path).unwrap();
    let gaps: Vec<u32> = (0..6).map(|i| 5 + (i % 3) * 2).collect();
    let view = fitmirror::transfer::DbView {
        index_in_clip: &gaps,
        ..db.view()
    };
    for compact in [false, true] {
        let elig = eligible_frames(&view, false, 0);
        let mut s = ExactSearch::with_store(
            &view,
            FeatureMode::Motion,
            [1.0; POSE_DIM],
            elig,
            3,
            SimdLevel::Scalar,
            compact,
        );
        let mut out = CandidateSet::with_capacity(3);
        let mut q = [0f32; POSE_DIM];
        for t in 0..15 {
            pose_vector(&synth::skeleton_at(t % 6), &mut q);
            s.push_query(&view, &q);
            s.top_n(&view, &mut out);
            assert!(!out.is_empty());
            for j in 0..view.len() {
                assert!(s.sq_distance(&view, j).is_finite());
            }
        }
    }
}

/// Recomputes every metadata section checksum, the table checksum and the
/// header checksum after an edit, so that the checks behind them run.
pub(super) fn reseal(b: &mut [u8]) {
    use xxhash_rust::xxh3::xxh3_64;
    let n = u32::from_le_bytes(b[80..84].try_into().unwrap()) as usize;
    for i in 0..n {
        let at = HEADER_LEN + i * SECTION_ENTRY_LEN;
        let e = SectionEntry::decode(&b[at..]);
        if e.kind != 5 {
            let sum = xxh3_64(&b[e.offset as usize..(e.offset + e.len) as usize]);
            b[at + 24..at + 32].copy_from_slice(&sum.to_le_bytes());
        }
    }
    let table = xxh3_64(&b[HEADER_LEN..HEADER_LEN + n * SECTION_ENTRY_LEN]);
    b[96..104].copy_from_slice(&table.to_le_bytes());
    let sum = xxh3_64(&b[..504]);
    b[504..512].copy_from_slice(&sum.to_le_bytes());
}

/// Reserved bytes and unknown flags, even with every checksum right, are
/// refused: a later format version may give them a meaning.
#[test]
fn reserved_bytes_and_unknown_flags_are_refused() {
    let dir = tempdir();
    let w = write_small(dir.path(), 4, 0);
    let d = dir.path();
    let p = with_bytes(&w.path, &d.join("res.garment"), |b| {
        b[470] = 1;
        reseal(b);
    });
    match open(&p) {
        Err(DbError::Reserved { offset: 470, .. }) => {}
        other => panic!("{other:?}"),
    }
    let p = with_bytes(&w.path, &d.join("hflags.garment"), |b| {
        b[92] = 4;
        reseal(b);
    });
    assert!(matches!(
        open(&p),
        Err(DbError::UnknownFlags {
            what: "header",
            flags: 4,
            ..
        })
    ));
    let p = with_bytes(&w.path, &d.join("sflags.garment"), |b| {
        b[HEADER_LEN + SECTION_ENTRY_LEN + 4] = 1;
        reseal(b);
    });
    match open(&p) {
        Err(DbError::UnknownFlags { what, flags: 1, .. }) => assert_eq!(what, "pose"),
        other => panic!("{other:?}"),
    }
    let p = with_bytes(&w.path, &d.join("rres.garment"), |b| {
        let e = section_of(b, 1);
        b[e.offset as usize + 512 * 2 + 500] = 9;
        reseal(b);
    });
    match open(&p) {
        Err(e @ DbError::BadFrame { frame: 2, .. }) => {
            assert!(e.to_string().contains("reserved"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    // Padding no checksum covers: open does not read it, verify refuses it.
    let p = with_bytes(&w.path, &d.join("pad.garment"), |b| b[4000] = 1);
    let db = open(&p).expect("page-0 padding is not read at open");
    match db.verify() {
        Err(DbError::NonZeroPadding { offset: 4000, .. }) => {}
        other => panic!("{other:?}"),
    }
}

/// Regression: one of 40 single-byte flips over a 15 MB database passed
/// `db verify`. Every byte of a small file (header, table, padding, every
/// section, PCA, pixels and the gaps between crops), each flipped in one
/// bit (bit `i % 8` of byte `i`, so every bit position is exercised), is
/// detected by open, a frame or verify.
#[test]
fn verify_detects_every_single_byte_change() {
    let dir = tempdir();
    let w = write_small(dir.path(), 2, 1);
    let orig = std::fs::read(&w.path).unwrap();
    open(&w.path).unwrap().verify().unwrap();
    let p = dir.path().join("flip.garment");
    let mut undetected = Vec::new();
    {
        for i in 0..orig.len() {
            let mask = 1u8 << (i % 8);
            let mut b = orig.clone();
            b[i] ^= mask;
            std::fs::write(&p, &b).unwrap();
            let detected = match open(&p) {
                Err(_) => true,
                Ok(db) => {
                    db.verify().is_err() || (0..db.len() as u32).any(|f| db.frame(f).is_err())
                }
            };
            if !detected {
                undetected.push((i, mask));
            }
        }
    }
    assert!(
        undetected.is_empty(),
        "{} of {} flips undetected, first {:?}",
        undetected.len(),
        orig.len(),
        &undetected[..undetected.len().min(10)]
    );
}

#[test]
fn random_mutations_never_panic() {
    let dir = tempdir();
    let w = write_small(dir.path(), 4, 2);
    let orig = std::fs::read(&w.path).unwrap();
    let good = open(&w.path).unwrap();
    let good_pose = good.view().pose.to_vec();
    let p = dir.path().join("mut.garment");
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    // Most mutations land in the first pages (header, table, metadata)
    // where the reader's logic is; some anywhere.
    let meta_end = section_of(&orig, 5).offset as usize;
    let (mut opened, mut rejected) = (0, 0);
    for round in 0..2000 {
        let mut b = orig.clone();
        let edits = 1 + rnd() % 4;
        for _ in 0..edits {
            let r = rnd();
            match r % 8 {
                0 => {
                    let cut = (rnd() as usize) % b.len();
                    b.truncate(cut);
                }
                1 => {
                    let i = (rnd() as usize) % b.len().max(1);
                    if let Some(x) = b.get_mut(i) {
                        *x ^= 1 << (rnd() % 8);
                    }
                }
                2 | 3 => {
                    let i = (rnd() as usize) % 1024.min(b.len().max(1));
                    if let Some(x) = b.get_mut(i) {
                        *x = rnd() as u8;
                    }
                }
                _ => {
                    let i = (rnd() as usize) % meta_end.min(b.len().max(1));
                    if let Some(x) = b.get_mut(i) {
                        *x = rnd() as u8;
                    }
                }
            }
        }
        // Sometimes fix the header checksum so the deeper checks run.
        if round % 3 == 0 && b.len() >= 512 {
            let sum = xxhash_rust::xxh3::xxh3_64(&b[..504]);
            b[504..512].copy_from_slice(&sum.to_le_bytes());
        }
        std::fs::write(&p, &b).unwrap();
        match open(&p) {
            Ok(db) => {
                opened += 1;
                let verified = db.verify().is_ok();
                for i in 0..db.len() as u32 + 1 {
                    let f = db.frame(i);
                    // Whatever passes its checks is what was written.
                    if let (Ok(f), true) = (f, verified) {
                        assert_eq!(f.pixels.data, &w.crops[i as usize].data[..]);
                        assert_eq!(f.skeleton, w.track.frames[i as usize]);
                    }
                }
                assert_eq!(db.view().pose, &good_pose[..]);
                let _ = db.pca();
            }
            Err(e) => {
                rejected += 1;
                assert!(e.to_string().contains("mut.garment"), "{e}");
            }
        }
    }
    // Mutations in zero padding are harmless and open; the rest is refused.
    assert!(
        rejected > 800 && opened > 50,
        "{opened} opened, {rejected} rejected"
    );
}
