// The RANSAC engine of the compiled estimators: one problem's whole LO-MSAC search.
//
// The loop of camgeo.robust.ransac (robust/_ransac.py, docs/solvers.md "The RANSAC
// engine"), hypothesis by hypothesis instead of in NumPy batches: minimal samples by
// sequential sampling without replacement (robust/sampling.h), every sample once in a
// random order when there are at most kExhaustive of them; MSAC scoring with Capel's
// bail-out test on growing prefixes of a random permutation of the data (a hypothesis
// whose inlier count falls below the 1e-3 quantile of Binomial(points, w), w the best raw
// inlier ratio, is dropped); Lebeda et al.'s LO' (refits to the inliers while the MSAC cost
// decreases) of each hypothesis with more raw inliers than any before it, unless nearly all
// its inliers are those of the last local optimization (the same basin); adaptive
// stopping at the confidence. The Python side reads the report into a RansacResult (its
// reasons, the test against chance).
//
// The wide local optimization of _ransac.py's _local_optimization, where the options ask
// for it and chance cannot explain the hypothesis (log10 NFA < 0 with the estimator's
// chance inlier probability): first lo_inner_samples minimal samples among the points
// within lo_threshold_factor thresholds (Chum et al.'s inner RANSAC, the best by MSAC cost
// seeds the refits when it beats the hypothesis), then refits to the points within a
// threshold shrinking from lo_threshold_factor thresholds to one, then the LO' refits.
//
// An Estimator provides: kSampleSize, kMaxModels, a Model type; num_data();
// solve(const std::int64_t* sample, Model* models) -> the number of models;
// squared_error(const Model&, std::int64_t i) (inf where a point cannot be an inlier);
// refine(const Model& start, const std::int64_t* inliers, std::int64_t count, Model* out)
// -> whether it gave a model.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "robust/random.h"

namespace camgeo {

struct RansacOptions {
  double threshold = 1.0;
  double confidence = 0.9999;
  std::int64_t max_iterations = 10000;
  std::uint64_t seed = 0;
  // The wide local optimization (1 and 0: LO' alone), and the chance inlier probability
  // that gates it (negative: the estimator gives none, the gate is open).
  double lo_threshold_factor = 1.0;
  std::int64_t lo_inner_samples = 0;
  double chance_probability = -1.0;
  // Samples drawn at least (the generic loop draws a first batch of 64 before it can
  // stop), within max_iterations.
  std::int64_t min_samples = 0;
};

template <typename Model>
struct RansacReport {
  bool found = false;
  Model model{};
  std::vector<bool> mask;  // the best model's inliers
  std::int64_t num_inliers = 0;
  double score = std::numeric_limits<double>::infinity();
  std::int64_t raw_inliers = 0;  // the most inliers of a hypothesis as solved
  std::int64_t drawn = 0, num_models = 0, num_degenerate = 0, num_rejected = 0, num_lo = 0;
  bool exhaustive = false;
  double needed = std::numeric_limits<double>::infinity();
};

// Samples needed for one all-inlier sample with probability `confidence` (required_iterations).
double required_iterations(std::int64_t k, std::int64_t n, int m, double confidence);

// The largest k with P(Binomial(n, w) <= k) < alpha, -1 when there is none.
std::int64_t binomial_lower_quantile(std::int64_t n, double w, double alpha);

// The probability that `samples` minimal samples held an all-inlier one (achieved_confidence).
double achieved_confidence(std::int64_t k, std::int64_t n, int m, std::int64_t samples);

// log P(X >= k) for X ~ Binomial(n, p), by a log-sum-exp of the terms j = k..n
// (robust/_ransac.py's _log_binomial_tail).
double log_binomial_tail(std::int64_t k, std::int64_t n, double p);

// log10 of the a-contrario number of false alarms of `count` inliers of n, m per sample,
// chance probability p0, `num_models` tested (robust/_ransac.py's _log10_nfa).
double log10_nfa(std::int64_t count, std::int64_t n, int m, double p0, std::int64_t num_models);

// robust/_ransac.py's ESTIMATOR_MAX_LOG10_NFA: the test against chance of the find_* estimators.
constexpr double kEstimatorMaxLog10Nfa = -2.0;

// pi t^2 over the bounding box of pixels (n, 2), each side at least 1 px, at most 1: how often
// an unrelated pixel falls within t (the estimators' chance_inlier_probability).
double pixel_chance_probability(const double* pixels, std::int64_t n, double threshold);

// Whether a search is a success by robust/_ransac.py's rules (SearchOutcome.result): a model
// with at least min_inliers inliers, its raw consensus beyond chance (log10 NFA at most
// max_log10_nfa, with chance probability p0), and the confidence reached.
template <typename Model>
bool search_success(const RansacReport<Model>& report, std::int64_t n, int m, double p0,
                    double confidence, std::int64_t min_inliers,
                    double max_log10_nfa = kEstimatorMaxLog10Nfa) {
  if (!report.found || report.num_inliers < min_inliers) return false;
  if (log10_nfa(report.raw_inliers, n, m, p0, report.num_models) > max_log10_nfa) return false;
  const double reached =
      report.exhaustive ? 1.0 : achieved_confidence(report.num_inliers, n, m, report.drawn);
  return reached >= confidence;
}

template <typename Estimator>
class LoMsac {
 public:
  using Model = typename Estimator::Model;
  static constexpr int kM = Estimator::kSampleSize;
  static constexpr std::int64_t kExhaustive = 300;
  static constexpr int kLoIterations = 4;
  static constexpr int kLoWideIterations = 2;
  static constexpr double kSameBasin = 0.95;
  static constexpr double kBailOutAlpha = 1e-3;

  LoMsac(const Estimator& estimator, const RansacOptions& options)
      : estimator_(estimator),
        options_(options),
        n_(estimator.num_data()),
        t2_(options.threshold * options.threshold),
        random_(options.seed),
        order_(n_) {
    report_.mask.assign(n_, false);
    random_.permutation(n_, order_.data());
  }

  RansacReport<Model> run() {
    const double total = combinations(n_, kM);
    if (total <= std::min<double>(kExhaustive, options_.max_iterations)) {
      run_exhaustive(static_cast<std::int64_t>(total));
    } else {
      std::int64_t sample[kM];
      while (report_.drawn < options_.max_iterations &&
             (report_.drawn < options_.min_samples ||
              static_cast<double>(report_.drawn) < report_.needed)) {
        draw(sample, n_);
        consider(sample);
      }
    }
    return report_;
  }

 private:
  static double combinations(std::int64_t n, int m) {
    double c = 1.0;
    for (int i = 0; i < m; ++i) c = c * static_cast<double>(n - i) / (i + 1);
    return std::round(c);
  }

  // m distinct indices in [0, population): the k-th uniform among the population - k not
  // taken (sampling.h's shift).
  void draw(std::int64_t* sample, std::int64_t population) {
    std::int64_t taken[kM];
    for (int k = 0; k < kM; ++k) {
      std::int64_t r = random_.below(population - k);
      int j = 0;
      while (j < k && r >= taken[j]) {
        ++r;
        ++j;
      }
      for (int t = k; t > j; --t) taken[t] = taken[t - 1];
      taken[j] = r;
      sample[k] = r;
    }
  }

  void run_exhaustive(std::int64_t total) {
    std::vector<std::int64_t> all;
    all.reserve(total * kM);
    std::int64_t c[kM];
    for (int k = 0; k < kM; ++k) c[k] = k;
    while (true) {
      all.insert(all.end(), c, c + kM);
      int k = kM - 1;
      while (k >= 0 && c[k] == n_ - kM + k) --k;
      if (k < 0) break;
      ++c[k];
      for (int j = k + 1; j < kM; ++j) c[j] = c[j - 1] + 1;
    }
    std::vector<std::int64_t> shuffled(total);
    random_.permutation(total, shuffled.data());
    for (std::int64_t s : shuffled) consider(all.data() + s * kM);
    report_.exhaustive = true;
  }

  void consider(const std::int64_t* sample) {
    ++report_.drawn;
    Model models[Estimator::kMaxModels];
    const int count = estimator_.solve(sample, models);
    if (count == 0) ++report_.num_degenerate;
    report_.num_models += count;
    for (int h = 0; h < count; ++h) consider_model(models[h]);
  }

  void consider_model(const Model& model) {
    std::int64_t inliers;
    double score;
    if (!score_with_bail_out(model, &inliers, &score)) {
      ++report_.num_rejected;
      return;
    }
    bool changed = false;
    if (score < report_.score) {
      report_.found = true;
      report_.model = model;
      report_.score = score;
      mask_of(model, &report_.mask);
      changed = true;
    }
    const bool most_raw = inliers > report_.raw_inliers;
    if (most_raw) {
      std::vector<bool> mask;
      if (changed) {
        mask = report_.mask;
      } else {
        mask_of(model, &mask);
      }
      if (!same_basin(mask)) changed |= optimize_locally(model, inliers, score, std::move(mask));
    }
    if (most_raw) {
      report_.raw_inliers = inliers;
      update_checkpoints();
    }
    if (changed) {
      report_.num_inliers = std::count(report_.mask.begin(), report_.mask.end(), true);
      report_.needed = required_iterations(report_.num_inliers, n_, kM, options_.confidence);
    }
  }

  // The MSAC score and inlier count of `model` over every point, unless the bail-out test
  // drops it at a checkpoint (false).
  bool score_with_bail_out(const Model& model, std::int64_t* inliers, double* score) {
    std::int64_t count = 0, start = 0;
    double cost = 0.0;
    for (std::size_t c = 0; c < checkpoints_.size(); ++c) {
      const std::int64_t stop = checkpoints_[c].first;
      for (std::int64_t k = start; k < stop; ++k) {
        const double e = estimator_.squared_error(model, order_[k]);
        count += e < t2_;
        cost += std::fmin(e, t2_);
      }
      start = stop;
      if (count <= checkpoints_[c].second) return false;
    }
    for (std::int64_t k = start; k < n_; ++k) {
      const double e = estimator_.squared_error(model, order_[k]);
      count += e < t2_;
      cost += std::fmin(e, t2_);
    }
    *inliers = count;
    *score = cost;
    return true;
  }

  // The checkpoints (points scored, the count at or below which a hypothesis is dropped)
  // for the best raw inlier ratio: robust/_ransac.py's _checkpoints and its quantiles.
  void update_checkpoints() {
    checkpoints_.clear();
    const double w = static_cast<double>(report_.raw_inliers) / static_cast<double>(n_);
    std::int64_t first = 32;
    if (w > 0.0 && w < 1.0) {
      const double needed = std::log(kBailOutAlpha) / std::log1p(-w);
      while (first < needed && 2 * first < 128) first *= 2;
    }
    for (std::int64_t stop : {first, std::int64_t{128}, std::int64_t{512}, std::int64_t{2048}}) {
      stop = std::min(stop, n_);
      checkpoints_.emplace_back(stop, binomial_lower_quantile(stop, w, kBailOutAlpha));
      if (stop == n_) break;
    }
  }

  void mask_of(const Model& model, std::vector<bool>* mask) {
    mask->assign(n_, false);
    for (std::int64_t i = 0; i < n_; ++i) (*mask)[i] = estimator_.squared_error(model, i) < t2_;
  }

  bool same_basin(const std::vector<bool>& mask) const {
    if (lo_mask_.empty()) return false;
    std::int64_t count = 0, shared = 0;
    for (std::int64_t i = 0; i < n_; ++i) {
      count += mask[i];
      shared += mask[i] && lo_mask_[i];
    }
    return static_cast<double>(shared) >= kSameBasin * static_cast<double>(count);
  }

  // The local optimization of a hypothesis with `count` raw inliers (_ransac.py's
  // _local_optimization): the inner samples and wide refits where the options ask for
  // them and chance cannot explain the hypothesis, then LO' (refits to the inliers while
  // the MSAC cost decreases); whether the result became the best model.
  bool optimize_locally(Model model, std::int64_t count, double score, std::vector<bool> mask) {
    double factor = options_.lo_threshold_factor;
    std::int64_t inner = options_.lo_inner_samples;
    if ((factor != 1.0 || inner != 0) && options_.chance_probability >= 0.0) {
      const double p0 = std::min(options_.chance_probability, 1.0);
      if (log10_nfa(count, n_, kM, p0, report_.num_models) >= 0.0) {
        factor = 1.0;
        inner = 0;
      }
    }
    Model current = model;
    std::vector<double> current_errors;
    if (factor > 1.0 || inner > 0) errors_of(current, &current_errors);
    if (inner > 0 && inner_samples(inner, factor, &model, &score, &mask, &current_errors)) {
      current = model;
    }
    const int steps = factor <= 1.0 ? kLoIterations : kLoIterations + kLoWideIterations;
    std::vector<std::int64_t> inliers;
    std::vector<double> candidate_errors;
    for (int step = 0; step < steps; ++step) {
      const double k = std::max(factor + (1.0 - factor) * step / kLoWideIterations, 1.0);
      const bool wide = k > 1.0;
      inliers.clear();
      if (wide) {
        for (std::int64_t i = 0; i < n_; ++i) {
          if (current_errors[i] < k * k * t2_) inliers.push_back(i);
        }
      } else {
        current = model;
        for (std::int64_t i = 0; i < n_; ++i) {
          if (mask[i]) inliers.push_back(i);
        }
      }
      if (static_cast<std::int64_t>(inliers.size()) <= kM) break;
      Model candidate;
      if (!estimator_.refine(current, inliers.data(), static_cast<std::int64_t>(inliers.size()),
                             &candidate)) {
        break;
      }
      const double candidate_score = errors_of(candidate, &candidate_errors);
      current = candidate;
      current_errors.swap(candidate_errors);
      if (candidate_score < score) {
        model = candidate;
        score = candidate_score;
        for (std::int64_t i = 0; i < n_; ++i) mask[i] = current_errors[i] < t2_;
        ++report_.num_lo;
      } else if (!wide) {
        break;
      }
    }
    lo_mask_ = mask;
    if (score < report_.score) {
      report_.found = true;
      report_.model = model;
      report_.score = score;
      report_.mask = std::move(mask);
      return true;
    }
    return false;
  }

  // The inner RANSAC: `inner` minimal samples among the points within `factor` thresholds
  // of the current model (errors), scored on every point; the best, where it beats *score,
  // replaces the model, its score, mask and errors (true).
  bool inner_samples(std::int64_t inner, double factor, Model* model, double* score,
                     std::vector<bool>* mask, std::vector<double>* errors) {
    std::vector<std::int64_t> pool;
    for (std::int64_t i = 0; i < n_; ++i) {
      if ((*errors)[i] < factor * factor * t2_) pool.push_back(i);
    }
    const auto size = static_cast<std::int64_t>(pool.size());
    if (size <= kM) return false;
    bool found = false;
    double best = *score;
    Model chosen;
    std::int64_t local[kM], sample[kM];
    Model models[Estimator::kMaxModels];
    for (std::int64_t s = 0; s < inner; ++s) {
      draw(local, size);
      for (int k = 0; k < kM; ++k) sample[k] = pool[local[k]];
      const int count = estimator_.solve(sample, models);
      for (int h = 0; h < count; ++h) {
        double cost = 0.0;
        for (std::int64_t i = 0; i < n_ && cost < best; ++i) {
          cost += std::fmin(estimator_.squared_error(models[h], i), t2_);
        }
        if (cost < best) {
          best = cost;
          chosen = models[h];
          found = true;
        }
      }
    }
    if (!found) return false;
    *model = chosen;
    *score = errors_of(chosen, errors);
    mask->assign(n_, false);
    for (std::int64_t i = 0; i < n_; ++i) (*mask)[i] = (*errors)[i] < t2_;
    ++report_.num_lo;
    return true;
  }

  // The squared errors of `model` at every point, and its MSAC score.
  double errors_of(const Model& model, std::vector<double>* errors) {
    errors->resize(n_);
    double cost = 0.0;
    for (std::int64_t i = 0; i < n_; ++i) {
      const double e = estimator_.squared_error(model, i);
      (*errors)[i] = e;
      cost += std::fmin(e, t2_);
    }
    return cost;
  }

  const Estimator& estimator_;
  RansacOptions options_;
  std::int64_t n_;
  double t2_;
  Random random_;
  std::vector<std::int64_t> order_;
  std::vector<std::pair<std::int64_t, std::int64_t>> checkpoints_;
  std::vector<bool> lo_mask_;
  RansacReport<Model> report_;
};

}  // namespace camgeo
