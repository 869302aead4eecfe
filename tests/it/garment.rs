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
use fitmirror::skeleton::{Intrinsics, JOINT_COUNT, Joint, Track};
use fitmirror::transfer::{POSE_DIM, pose_vector};

use crate::util::tempdir;

fn meta(name: &str) -> GarmentMeta {
    GarmentMeta {
        name: name.into(),
        display_name: format!("Garment {name}"),
        intrinsics: Intrinsics::default(),
        matte: Matte::Blue,
        created_unix_s: 1_700_000_000,
    }
}

/// A deterministic premultiplied crop for frame `i`.
fn crop_for(i: usize) -> RgbaImage {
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

struct Written {
    path: PathBuf,
    track: Track,
    crops: Vec<RgbaImage>,
    origins: Vec<[i32; 2]>,
}

/// Writes a small database directly (no keying): `n` frames in clips of 4.
fn write_small(dir: &Path, n: usize, pca_dims: u32) -> Written {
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

fn open(p: &Path) -> Result<GarmentDb, DbError> {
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
fn sections(bytes: &[u8]) -> Vec<SectionEntry> {
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as usize;
    (0..n)
        .map(|i| SectionEntry::decode(&bytes[HEADER_LEN + i * SECTION_ENTRY_LEN..]))
        .collect()
}

fn section_of(bytes: &[u8], kind: u32) -> SectionEntry {
    sections(bytes)
        .into_iter()
        .find(|e| e.kind == kind)
        .unwrap()
}

fn with_bytes(src: &Path, dst: &Path, f: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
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
fn assert_serves(db: &GarmentDb, w: &Written) {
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
fn reseal(b: &mut [u8]) {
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

// ---------------------------------------------------------------------------
// Ingest from synthetic capture folders.

#[path = "garment_synth.rs"]
pub(super) mod synth;

use fitmirror::garment::build::{BuildError, BuildInputs, BuildParams, FrameError, build};
use fitmirror::garment::key::{KeyParams, Source, key_frame};
use synth::{SynthSpec, write_capture};

fn inputs(dir: &Path, spec: &SynthSpec, out: &Path) -> BuildInputs {
    BuildInputs {
        frames_dir: dir.join("frames"),
        skeleton: dir.join("skeleton.csv"),
        masks_dir: None,
        out: out.to_path_buf(),
        name: "synthetic-shirt".into(),
        display_name: "Synthetic shirt".into(),
        intrinsics: Some(spec.intrinsics()),
        created_unix_s: 1_700_000_000,
    }
}

/// Mean absolute alpha error (0..1) over all pixels and over the edge band
/// (pixels whose true alpha is strictly between 0 and 1, or next to one).
fn alpha_errors(got: &[u8], truth: &[u8], w: usize) -> (f64, f64) {
    let n = truth.len();
    let h = n / w;
    let mut all = 0f64;
    let (mut edge, mut edge_n) = (0f64, 0usize);
    for i in 0..n {
        let e = (got[i] as f64 - truth[i] as f64).abs() / 255.0;
        all += e;
        let (x, y) = (i % w, i / w);
        let near_soft = (y.saturating_sub(1)..(y + 2).min(h)).any(|yy| {
            (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| {
                let t = truth[yy * w + xx];
                t != 0 && t != 255
            })
        });
        if near_soft {
            edge += e;
            edge_n += 1;
        }
    }
    (all / n as f64, edge / edge_n.max(1) as f64)
}

#[test]
fn keying_matches_known_alpha_with_soft_edges_and_spill() {
    for green in [false, true] {
        let spec = SynthSpec {
            width: 320,
            height: 240,
            green,
            ..SynthSpec::default()
        };
        let (mut worst_all, mut worst_edge) = (0f64, 0f64);
        let mut rim_err = 0f64;
        let mut rim_n = 0usize;
        let mut raw_rim = f64::INFINITY;
        for i in [0usize, 4, 9] {
            let s = synth::skeleton_at(i);
            let f = synth::draw(&spec, i, &s);
            let src = Source {
                width: spec.width,
                height: spec.height,
                channels: 3,
                data: &f.rgb,
            };
            let k = key_frame(&src, &KeyParams::default()).unwrap();
            let got: Vec<u8> = k.image.data.chunks_exact(4).map(|p| p[3]).collect();
            let (all, edge) = alpha_errors(&got, &f.alpha, spec.width as usize);
            worst_all = worst_all.max(all);
            worst_edge = worst_edge.max(edge);
            // Spill: on the opaque rim (3 px inside the edge, where the
            // drawing adds up to `spill` of the backdrop's key channel) the
            // key channel must come back close to the garment's own.
            let kc = if green { 1 } else { 2 };
            let w = spec.width as usize;
            let (mut raw_err, mut raw_n) = (0f64, 0usize);
            for (i, px) in k.image.data.chunks_exact(4).enumerate() {
                let (x, y) = (i % w, i / w);
                let rim = f.alpha[i] == 255
                    && (y.saturating_sub(3)..(y + 4).min(spec.height as usize)).any(|yy| {
                        (x.saturating_sub(3)..(x + 4).min(w)).any(|xx| f.alpha[yy * w + xx] < 255)
                    });
                if rim && px[3] == 255 {
                    rim_err += (px[kc] as f64 - f.clean[i * 3 + kc] as f64).abs();
                    rim_n += 1;
                    raw_err += (f.rgb[i * 3 + kc] as f64 - f.clean[i * 3 + kc] as f64).abs();
                    raw_n += 1;
                }
            }
            raw_rim = raw_rim.min(raw_err / raw_n.max(1) as f64);
            eprintln!(
                "  frame {i}: key-channel error on the opaque rim {:.1} levels before keying, {:.1} after",
                raw_err / raw_n.max(1) as f64,
                rim_err / rim_n.max(1) as f64
            );
        }
        let spill_left = rim_err / rim_n.max(1) as f64;
        eprintln!(
            "keying ({}): alpha MAE {worst_all:.4} overall, {worst_edge:.4} on edges; \
             key-channel error on the opaque rim {spill_left:.2} levels",
            if green { "green" } else { "blue" }
        );
        // Stated bounds: overall MAE under 0.004, edge-band MAE under 0.08,
        // mean key-channel error on the opaque rim under 3 levels (the
        // drawn spill puts it above 4 before keying).
        assert!(rim_n > 100, "rim too small to measure: {rim_n}");
        assert!(
            raw_rim > 4.0,
            "the test frames have too little spill: {raw_rim}"
        );
        assert!(worst_all < 0.004, "overall alpha MAE {worst_all}");
        assert!(worst_edge < 0.08, "edge alpha MAE {worst_edge}");
        assert!(spill_left < 3.0, "spill left {spill_left}");
    }
}

#[test]
fn ingest_with_masks_round_trips_pixels_skeletons_clips_features() {
    let dir = tempdir();
    let cap = dir.path().join("cap");
    let spec = SynthSpec::default();
    let track = write_capture(&cap, &spec);
    // Masks = the exact alpha, so the expected pixels are known exactly.
    let masks = cap.join("masks");
    std::fs::create_dir_all(&masks).unwrap();
    for e in std::fs::read_dir(cap.join("alpha")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, masks.join(p.file_name().unwrap())).unwrap();
    }
    let out = dir.path().join("m.garment");
    let mut inp = inputs(&cap, &spec, &out);
    inp.masks_dir = Some(masks.clone());
    let params = BuildParams {
        jobs: 2,
        ..BuildParams::default()
    };
    let report = build(&inp, &params, false).expect("build");
    assert!(report.skipped.is_empty());
    assert_eq!(report.summary.frames as usize, spec.frames);
    let db = open(&out).unwrap();
    assert_eq!(db.len(), spec.frames);
    assert_eq!(db.matte(), Matte::Masks);
    assert_eq!(db.clip_count(), spec.frames.div_ceil(spec.clip_len) as u32);
    assert_eq!(db.display_name(), "Synthetic shirt");
    let k = spec.intrinsics();
    let view = db.view();
    let mut pv = [0f32; POSE_DIM];
    for i in 0..spec.frames {
        let f = db.frame(i as u32).unwrap();
        assert_eq!(f.skeleton, track.frames[i], "frame {i}");
        assert_eq!(f.clip, track.clips[i]);
        assert_eq!(f.index_in_clip as usize, i % spec.clip_len);
        pose_vector(&track.frames[i], &mut pv);
        assert_eq!(view.pose_of(i), &pv[..]);
        for (j, p) in f.skeleton.joints.iter().enumerate() {
            let uv = k.project(*p).unwrap();
            assert!((uv[0] - f.joints_2d[j][0]).abs() < 1e-3);
            assert!((uv[1] - f.joints_2d[j][1]).abs() < 1e-3);
        }
        // Pixels: premultiplied capture colour times the mask, within
        // rounding; everything outside the crop has zero alpha.
        let rgb = image::open(cap.join(format!("frames/{i:06}.png")))
            .unwrap()
            .into_rgb8();
        let m = image::open(masks.join(format!("{i:06}.png")))
            .unwrap()
            .into_luma8();
        let (ox, oy) = (f.origin[0] as u32, f.origin[1] as u32);
        let mut inside = 0u64;
        for y in 0..spec.height {
            for x in 0..spec.width {
                let a = m.get_pixel(x, y).0[0];
                let in_crop =
                    x >= ox && y >= oy && x < ox + f.pixels.width && y < oy + f.pixels.height;
                if !in_crop {
                    assert_eq!(a, 0, "frame {i}: garment at ({x}, {y}) outside the crop");
                    continue;
                }
                let o = ((y - oy) as usize) * f.pixels.stride + ((x - ox) as usize) * 4;
                let got = &f.pixels.data[o..o + 4];
                assert_eq!(got[3], a);
                let c = rgb.get_pixel(x, y).0;
                for ch in 0..3 {
                    let want = c[ch] as f32 * a as f32 / 255.0;
                    assert!((got[ch] as f32 - want).abs() <= 1.0, "frame {i} ({x},{y})");
                }
                inside += u64::from(a > 0);
            }
        }
        assert!(inside > 500, "frame {i}: garment too small ({inside} px)");
    }
    db.verify().unwrap();
}

fn bin(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(crate::util::fitmirror_bin())
        .args(args)
        .output()
        .expect("run fitmirror")
}

#[test]
fn cli_builds_inspects_and_verifies_a_keyed_capture() {
    let dir = tempdir();
    let cap = dir.path().join("cap");
    let spec = SynthSpec {
        width: 320,
        height: 240,
        frames: 10,
        ..SynthSpec::default()
    };
    write_capture(&cap, &spec);
    let out = dir.path().join("shirt.garment");
    let o = bin(&[
        "db".as_ref(),
        "build".as_ref(),
        "--capture".as_ref(),
        cap.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--jobs".as_ref(),
        "2".as_ref(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("10 frames") && stdout.contains("key blue"),
        "{stdout}"
    );

    // The keyed matte against the exact alpha, through the file.
    let db = open(&out).unwrap();
    assert_eq!(db.name(), "synthetic-shirt");
    assert_eq!(db.matte(), Matte::Blue);
    let (mut err, mut n) = (0f64, 0usize);
    for i in 0..db.len() {
        let f = db.frame(i as u32).unwrap();
        let truth = image::open(cap.join(format!("alpha/{i:06}.png")))
            .unwrap()
            .into_luma8();
        for (x, y, t) in truth.enumerate_pixels() {
            let (cx, cy) = (x as i32 - f.origin[0], y as i32 - f.origin[1]);
            let a = if cx >= 0
                && cy >= 0
                && (cx as u32) < f.pixels.width
                && (cy as u32) < f.pixels.height
            {
                f.pixels.data[cy as usize * f.pixels.stride + cx as usize * 4 + 3]
            } else {
                0
            };
            err += (a as f64 - t.0[0] as f64).abs() / 255.0;
            n += 1;
        }
    }
    assert!(err / (n as f64) < 0.01, "alpha MAE {}", err / n as f64);
    drop(db);

    let sheet = dir.path().join("sheet.png");
    let o = bin(&[
        "db".as_ref(),
        "inspect".as_ref(),
        out.as_os_str(),
        "--sheet".as_ref(),
        sheet.as_os_str(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("10 in 2 clips") && stdout.contains("PCA 60 -> 16"),
        "{stdout}"
    );
    let img = image::open(&sheet).unwrap();
    assert!(img.width() > 400 && img.height() > 200);

    let o = bin(&["db".as_ref(), "verify".as_ref(), out.as_os_str()]);
    assert!(o.status.success());
    // Damage frame 6's pixels: verify fails and names the frame.
    let bad = with_bytes(&out, &dir.path().join("bad.garment"), |b| {
        let px = section_of(b, 5);
        let frames = section_of(b, 1);
        let rec = &b[frames.offset as usize + 512 * 6..];
        let off = u64::from_le_bytes(rec[32..40].try_into().unwrap());
        b[(px.offset + off) as usize + 40] ^= 0x55;
    });
    let o = bin(&[
        "db".as_ref(),
        "verify".as_ref(),
        out.as_os_str(),
        bad.as_os_str(),
    ]);
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(o.status.code(), Some(2), "{all}");
    assert!(
        all.contains("bad.garment: frame 6: pixel checksum mismatch"),
        "{all}"
    );
    assert!(all.contains("shirt.garment: ok"), "{all}");
}

#[test]
fn bad_input_names_the_frame_and_skip_bad_builds_the_rest() {
    let dir = tempdir();
    let cap = dir.path().join("cap");
    let spec = SynthSpec {
        frames: 12,
        clip_len: 6,
        write_alpha: false,
        ..SynthSpec::default()
    };
    write_capture(&cap, &spec);
    let out = dir.path().join("x.garment");
    let run = |skip_bad: bool| {
        let params = BuildParams {
            skip_bad,
            jobs: 2,
            ..BuildParams::default()
        };
        build(&inputs(&cap, &spec, &out), &params, false)
    };
    let frame_err = |r: Result<_, BuildError>| match r {
        Err(BuildError::Frame { index, source, .. }) => (index, source),
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("bad input was accepted"),
    };
    let frames = cap.join("frames");
    // Missing frame 3.
    let f3 = frames.join("000003.png");
    let keep = std::fs::read(&f3).unwrap();
    std::fs::remove_file(&f3).unwrap();
    let (i, e) = frame_err(run(false));
    assert_eq!(i, 3);
    assert!(matches!(e, FrameError::NoImage), "{e}");
    // Unreadable frame 3.
    std::fs::write(&f3, b"not a png").unwrap();
    let (i, e) = frame_err(run(false));
    assert!(i == 3 && matches!(e, FrameError::Read(_)), "{i} {e}");
    std::fs::write(&f3, &keep).unwrap();
    // Wrong size frame 5.
    let f5 = frames.join("000005.png");
    let keep5 = std::fs::read(&f5).unwrap();
    image::RgbImage::new(10, 10).save(&f5).unwrap();
    let (i, e) = frame_err(run(false));
    assert!(
        i == 5 && matches!(e, FrameError::Size { got_w: 10, .. }),
        "{i} {e}"
    );
    // Non-finite joint in frame 8's row.
    let csv_path = cap.join("skeleton.csv");
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
    let fields: Vec<&str> = lines[9].split(',').collect();
    let mut fields: Vec<String> = fields.iter().map(|s| s.to_string()).collect();
    fields[2 + 4 * Joint::ElbowLeft.index()] = "nan".into();
    lines[9] = fields.join(",");
    std::fs::write(&csv_path, lines.join("\n") + "\n").unwrap();
    // Frame 5 is still the wrong size: the first bad frame is named.
    let (i, _) = frame_err(run(false));
    assert_eq!(i, 5);
    std::fs::write(&f5, &keep5).unwrap();
    let (i, e) = frame_err(run(false));
    assert_eq!(i, 8);
    match &e {
        FrameError::NonFinite { joint, line, .. } => {
            assert_eq!((*joint, *line), ("ElbowLeft", 10));
        }
        other => panic!("{other}"),
    }
    // An extra frame without a skeleton row.
    std::fs::copy(frames.join("000000.png"), frames.join("000012.png")).unwrap();
    // skip-bad: frames 3 (unreadable), 8 (NaN), 12 (no row) are left out.
    std::fs::write(&f3, b"not a png").unwrap();
    let report = run(true).expect("skip-bad build");
    let skipped: Vec<usize> = report.skipped.iter().map(|s| s.index).collect();
    assert_eq!(skipped, vec![3, 8, 12]);
    assert!(matches!(
        report.skipped[2].error,
        FrameError::NoSkeleton { rows: 12 }
    ));
    let db = open(&out).unwrap();
    assert_eq!(db.len(), 10);
    let v = db.view();
    // A dropped frame splits its clip: the frames after it start a new
    // clip (fresh ids 2 and 3, above the track's 0 and 1) at index 0.
    assert_eq!(v.index_in_clip, &[0, 1, 2, 0, 1, 0, 1, 0, 1, 2]);
    assert_eq!(v.clip, &[0, 0, 0, 2, 2, 1, 1, 3, 3, 3]);
    assert_eq!(db.source_frame(3), Some(4));
    db.verify().unwrap();
    assert_eq!(v.clip_break(), None);
    // The mirror opens it, and shows its frames to a shopper.
    assert_skip_bad_database_plays(&db);
    // Without skip-bad the count mismatch alone is an error naming frame 12.
    std::fs::write(&f3, &keep).unwrap();
    std::fs::write(&csv_path, &csv).unwrap();
    let (i, e) = frame_err(run(false));
    assert!(
        i == 12 && matches!(e, FrameError::NoSkeleton { .. }),
        "{i} {e}"
    );
}

/// The engine (what the mirror builds on a garment) accepts `db` and picks
/// a frame for each of a few shopper poses.
fn assert_skip_bad_database_plays(db: &GarmentDb) {
    use fitmirror::transfer::{Engine, FeatureMode, TransferParams};
    for mode in [FeatureMode::Pose, FeatureMode::Motion] {
        let params = TransferParams {
            mode,
            ..TransferParams::default()
        };
        let mut e = Engine::new(db.view(), &params, None).expect("the engine opens it");
        let mut decided = 0;
        for t in 0..40 {
            let s = db.frame((t % db.len()) as u32).expect("frame").skeleton;
            decided += e.push(db.view(), &s).map_or(0, |_| 1);
        }
        assert!(decided > 0, "{mode:?}: no decision");
    }
}

/// Regression: `db build --skip-bad` on a capture with a bad frame wrote a
/// database with a gap in `index_in_clip` that `db verify` accepted and the
/// mirror refused ("database clip structure is broken at frame 364").
/// A database whose indices skip is now refused at open and by `verify`,
/// with the engine's rule.
#[test]
fn a_database_with_an_index_gap_is_refused_like_the_mirror_refuses_it() {
    let dir = tempdir();
    let w = write_small(dir.path(), 8, 0);
    let mut b = std::fs::read(&w.path).unwrap();
    // index_in_clip of frame 2 (clips of 4: 0 1 2 3 | 0 1 2 3) becomes 3,
    // in its section and its record.
    let n = u32::from_le_bytes(b[80..84].try_into().unwrap()) as usize;
    let mut frames_at = 0;
    for i in 0..n {
        let e = SectionEntry::decode(&b[HEADER_LEN + i * SECTION_ENTRY_LEN..]);
        match e.kind {
            1 => frames_at = e.offset as usize,
            4 => b[e.offset as usize + 8..e.offset as usize + 12]
                .copy_from_slice(&3u32.to_le_bytes()),
            _ => {}
        }
    }
    let rec = frames_at + 2 * fitmirror::garment::format::FRAME_RECORD_LEN;
    b[rec + 4..rec + 8].copy_from_slice(&3u32.to_le_bytes());
    reseal(&mut b);
    std::fs::write(&w.path, &b).unwrap();
    let err = open(&w.path).expect_err("a gap must be refused");
    assert_eq!(err.frame(), Some(2), "{err}");
    assert!(
        err.to_string().contains(fitmirror::transfer::CLIP_RULE),
        "{err}"
    );
}
