//! MPI for `ldem`: the `ldem_core::part::Transport` between the parts of a lattice when each part is an MPI
//! rank (`docs/parallel.md`). Built with the feature `mpi` only (on a system MPI; Open MPI
//! from `libopenmpi-dev` here); without it the crate is empty.
//!
//! Halo positions go by non-blocking point-to-point messages between neighbouring ranks; a
//! step's contributions by `MPI_Allgatherv` of their bytes, which every rank then combines in
//! rank order: no floating-point reduction is done by MPI, so the sums do not depend on the
//! rank count. `Mpi::traffic` counts the bytes and the time each rank spends in its calls.
#![cfg(feature = "mpi")]

use ldem_core::part::Transport;
use mpi::datatype::PartitionMut;
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::{Count, Threading};
use std::time::Instant;

/// Whether this process was started by an MPI launcher (`mpirun`, `srun`): the environment
/// variables Open MPI, MPICH and PMIx set for each rank.
pub fn launched() -> bool {
    [
        "OMPI_COMM_WORLD_SIZE",
        "PMI_SIZE",
        "PMIX_RANK",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .any(|v| std::env::var_os(v).is_some())
}

/// Ends every rank of the job with `code` (`MPI_Abort` on the world), from anywhere (a panic
/// hook): MPI must have been initialised ([`World::init`]).
pub fn abort_world(code: i32) -> ! {
    SimpleCommunicator::world().abort(code)
}

/// Whether every rank of the world says `true` (a collective; MPI initialised).
pub fn all_true(mine: bool) -> bool {
    let w = SimpleCommunicator::world();
    let mut all = vec![0u8; w.size() as usize];
    w.all_gather_into(&u8::from(mine), &mut all[..]);
    all.iter().all(|&b| b != 0)
}

/// Rank 0's value, at every rank of the world (a collective; MPI initialised).
pub fn first_u64(mine: u64) -> u64 {
    let w = SimpleCommunicator::world();
    let mut v = mine;
    w.process_at_rank(0).broadcast_into(&mut v);
    v
}

/// MPI, initialised for the process (finalised when dropped).
pub struct World {
    _universe: Universe,
    world: SimpleCommunicator,
}

impl World {
    /// Initialises MPI. The run's MPI calls come from one thread at a time but not always the
    /// main one (the run loop runs on its thread pool): `MPI_THREAD_SERIALIZED` is asked for.
    pub fn init() -> Result<World, String> {
        let (universe, provided) = mpi::initialize_with_threading(Threading::Serialized)
            .ok_or_else(|| "MPI was initialised twice".to_string())?;
        if provided < Threading::Serialized {
            return Err(format!(
                "the MPI library gives thread support {provided:?}; ldem needs MPI_THREAD_SERIALIZED (its run loop calls MPI from a worker thread, one call at a time)"
            ));
        }
        let world = universe.world();
        Ok(World {
            _universe: universe,
            world,
        })
    }

    /// This rank and the number of ranks.
    pub fn rank(&self) -> (usize, usize) {
        (self.world.rank() as usize, self.world.size() as usize)
    }

    /// The transport of this rank over the world communicator.
    pub fn transport(&self) -> Mpi {
        Mpi {
            world: self.world.duplicate(),
            traffic: Traffic::default(),
        }
    }

    /// Ends every rank of the job with `code` (`MPI_Abort`): for an error on one rank that
    /// the others cannot know of, which would otherwise wait for it forever.
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

/// What a rank sent and waited for: seconds spent in MPI calls (sending, and waiting for the
/// other ranks), per kind of call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Traffic {
    /// Halo exchanges (one per step), the bytes this rank sent in them, their seconds.
    pub exchanges: u64,
    pub halo_bytes: u64,
    pub halo_seconds: f64,
    /// Collectives of every rank (the steps' contributions, the agreements before a step), the
    /// bytes this rank contributed to them, their seconds.
    pub collectives: u64,
    pub collective_bytes: u64,
    pub collective_seconds: f64,
    /// Gathers at rank 0 (the whole state for frames and the end, the parts' checkpoint
    /// files), the bytes this rank sent in them, their seconds.
    pub gathers: u64,
    pub gather_bytes: u64,
    pub gather_seconds: f64,
}

/// The transport between the ranks of a communicator: rank `k` is part `k`.
pub struct Mpi {
    world: SimpleCommunicator,
    traffic: Traffic,
}

// SAFETY: an `Mpi` is used by one thread at a time (it is moved into the run's thread pool and
// used from there), and MPI is initialised with `MPI_THREAD_SERIALIZED` (`World::init`), which
// allows calls from any thread as long as no two are made at once.
unsafe impl Send for Mpi {}

impl Mpi {
    /// The bytes and seconds so far.
    pub fn traffic(&self) -> Traffic {
        self.traffic
    }

    fn counts(&self, n: usize) -> Vec<Count> {
        let mut all = vec![0 as Count; self.world.size() as usize];
        let n = count(n);
        self.world.all_gather_into(&n, &mut all[..]);
        all
    }
}

/// A message length as MPI's count (a part's share beyond 2^31 - 1 bytes ends the job: it
/// would need a lattice of some 10^8 bars per rank gathered at once).
/// The tag of [`Transport::gather_each`]'s messages (the halo's are tag 0).
const GATHER_TAG: mpi::Tag = 7;

fn count(n: usize) -> Count {
    match Count::try_from(n) {
        Ok(c) => c,
        Err(_) => {
            eprintln!(
                "ldem: a message of {n} bytes between ranks is more than MPI's 2^31 - 1 per call: use more ranks"
            );
            SimpleCommunicator::world().abort(70)
        }
    }
}

fn displacements(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0 as Count, |at, &c| {
            let d = *at;
            *at += c;
            Some(d)
        })
        .collect()
}

fn split(buf: Vec<u8>, counts: &[Count]) -> Vec<Vec<u8>> {
    let mut at = 0usize;
    counts
        .iter()
        .map(|&c| {
            let v = buf[at..at + c as usize].to_vec();
            at += c as usize;
            v
        })
        .collect()
}

impl Transport for Mpi {
    fn part(&self) -> (usize, usize) {
        (self.world.rank() as usize, self.world.size() as usize)
    }

    fn exchange(
        &mut self,
        send: Vec<(usize, Vec<f64>)>,
        receive: &[(usize, usize)],
    ) -> Vec<Vec<f64>> {
        let t = Instant::now();
        let mut bufs: Vec<Vec<f64>> = receive.iter().map(|&(_, n)| vec![0.0; n]).collect();
        let world = &self.world;
        mpi::request::scope(|scope| {
            let mut reqs = Vec::with_capacity(send.len() + receive.len());
            for ((q, _), buf) in receive.iter().zip(bufs.iter_mut()) {
                reqs.push(
                    world
                        .process_at_rank(*q as i32)
                        .immediate_receive_into(scope, &mut buf[..]),
                );
            }
            for (q, v) in &send {
                reqs.push(
                    world
                        .process_at_rank(*q as i32)
                        .immediate_send(scope, &v[..]),
                );
            }
            for r in reqs {
                r.wait();
            }
        });
        self.traffic.exchanges += 1;
        self.traffic.halo_bytes += send.iter().map(|(_, v)| 8 * v.len() as u64).sum::<u64>();
        self.traffic.halo_seconds += t.elapsed().as_secs_f64();
        bufs
    }

    /// The receives posted first, each send posted as `work` hands it over, then every
    /// request waited for. The halo's seconds are those spent posting and waiting, not in
    /// `work`.
    fn exchange_during(
        &mut self,
        receive: &[(usize, usize)],
        work: &mut ldem_core::part::HaloWork<'_>,
    ) -> Vec<Vec<f64>> {
        let t0 = Instant::now();
        let mut bufs: Vec<Vec<f64>> = receive.iter().map(|&(_, n)| vec![0.0; n]).collect();
        // The sends' buffers live until every request is waited for: one cell per send (at
        // most two per peer, `Transport::exchange_during`), filled as `work` posts them.
        let size = self.world.size() as usize;
        let store: Vec<std::cell::OnceCell<Vec<f64>>> =
            (0..2 * size).map(|_| std::cell::OnceCell::new()).collect();
        let world = &self.world;
        let (mut sent, mut bytes, mut posting, mut waiting) = (0usize, 0u64, 0.0f64, 0.0f64);
        mpi::request::scope(|scope| {
            let mut reqs = Vec::with_capacity(receive.len() + store.len());
            for ((q, _), buf) in receive.iter().zip(bufs.iter_mut()) {
                reqs.push(
                    world
                        .process_at_rank(*q as i32)
                        .immediate_receive_into(scope, &mut buf[..]),
                );
            }
            posting += t0.elapsed().as_secs_f64();
            work(&mut |s| {
                let p = Instant::now();
                for (q, v) in s {
                    bytes += 8 * v.len() as u64;
                    let Some(cell) = store.get(sent) else {
                        panic!("more than two sends to a peer in one halo exchange");
                    };
                    sent += 1;
                    let v = cell.get_or_init(|| v);
                    reqs.push(
                        world
                            .process_at_rank(q as i32)
                            .immediate_send(scope, &v[..]),
                    );
                }
                posting += p.elapsed().as_secs_f64();
            });
            let t = Instant::now();
            for r in reqs {
                r.wait();
            }
            waiting = t.elapsed().as_secs_f64();
        });
        self.traffic.exchanges += 1;
        self.traffic.halo_bytes += bytes;
        self.traffic.halo_seconds += posting + waiting;
        bufs
    }

    /// The counts start again: the run's preparation (a rank that prepares only its share
    /// waits for rank 0's whole preparation) is not the stepping's traffic.
    fn stepping_starts(&mut self) {
        self.traffic = Traffic::default();
    }

    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let t = Instant::now();
        let counts = self.counts(mine.len());
        let displs = displacements(&counts);
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        let mut buf = vec![0u8; total];
        {
            let mut p = PartitionMut::new(&mut buf[..], &counts[..], &displs[..]);
            self.world.all_gather_varcount_into(&mine[..], &mut p);
        }
        self.traffic.collectives += 1;
        self.traffic.collective_bytes += mine.len() as u64;
        self.traffic.collective_seconds += t.elapsed().as_secs_f64();
        split(buf, &counts)
    }

    fn all_gather_byte(&mut self, mine: u8) -> Vec<u8> {
        let t = Instant::now();
        let mut all = vec![0u8; self.world.size() as usize];
        self.world.all_gather_into(&mine, &mut all[..]);
        self.traffic.collectives += 1;
        self.traffic.collective_bytes += 1;
        self.traffic.collective_seconds += t.elapsed().as_secs_f64();
        all
    }

    /// Point to point, one rank after the other: rank 0 receives rank `k`'s bytes once it has
    /// taken rank `k - 1`'s (one message of at most 2^31 - 1 bytes per rank, however large
    /// the whole).
    fn gather_each(&mut self, mine: Vec<u8>, take: &mut dyn FnMut(usize, Vec<u8>)) -> bool {
        let t = Instant::now();
        let _ = count(mine.len());
        self.traffic.gathers += 1;
        self.traffic.gather_bytes += mine.len() as u64;
        let root = self.world.rank() == 0;
        if root {
            take(0, mine);
            for k in 1..self.world.size() {
                let (bytes, _) = self
                    .world
                    .process_at_rank(k)
                    .receive_vec_with_tag::<u8>(GATHER_TAG);
                take(k as usize, bytes);
            }
        } else {
            self.world
                .process_at_rank(0)
                .send_with_tag(&mine[..], GATHER_TAG);
        }
        self.traffic.gather_seconds += t.elapsed().as_secs_f64();
        root
    }

    fn gather(&mut self, mine: Vec<u8>) -> Option<Vec<Vec<u8>>> {
        let t = Instant::now();
        let root = self.world.process_at_rank(0);
        let n = count(mine.len());
        let out = if self.world.rank() == 0 {
            let mut counts = vec![0 as Count; self.world.size() as usize];
            root.gather_into_root(&n, &mut counts[..]);
            let displs = displacements(&counts);
            let total: usize = counts.iter().map(|&c| c as usize).sum();
            let mut buf = vec![0u8; total];
            {
                let mut p = PartitionMut::new(&mut buf[..], &counts[..], &displs[..]);
                root.gather_varcount_into_root(&mine[..], &mut p);
            }
            Some(split(buf, &counts))
        } else {
            root.gather_into(&n);
            root.gather_varcount_into(&mine[..]);
            None
        };
        self.traffic.gathers += 1;
        self.traffic.gather_bytes += mine.len() as u64;
        self.traffic.gather_seconds += t.elapsed().as_secs_f64();
        out
    }
}
