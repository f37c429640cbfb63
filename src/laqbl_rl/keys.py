"""Tensordict key names shared by the environments, transforms, models and training (one place).

Every entry is a fixed-shape tensor, so tensordicts survive multi-process collectors, replay buffers
and checkpoints. Shapes are given for a batch ``[B]`` of environments; ``P`` is the number of
propositions of the environment, ``K`` the belief's support cap and ``N`` the graph's node cap.
"""

# -- written by the base environments ------------------------------------------------------------
OBSERVATION = "observation"  #: the state image (grid: float [B,13,7,7]; pipe: uint8 [B,3,60,80])
LABELS = "labels"  #: bool [B,P]: the labeling function L(s): propositions true in the current state
ACTION = "action"  #: int64 [B]: the move chosen by the action policy
STEP_COUNT = "step_count"  #: int64 [B,1]: env steps taken in this episode (move and query steps alike)

# -- EventDetector -------------------------------------------------------------------------------
DETECTOR_OUTPUT = "detector_output"  #: float [B,P+1]: O(p|s) over P' = P + null (last column)
DETECTOR_KIND = "detector_kind"  #: int64 [B]: which detector this episode drew (evaluation only)
UNCERTAIN_CELL = "uncertain_cell"  #: bool [B]: the true event here lies in an uncertain group (an ab cell)

# -- QueryTurns / QueryAsAction / RegularQuery -----------------------------------------------------
QUERY = "query"  #: int64 [B]: the query policy's decision (1 = query the detector)
PHASE = "phase"  #: int64 [B]: 0 on a move step (action policy acts), 1 on a query step
QUERIED = "queried"  #: bool [B]: the detector was queried at this step (its output reached the belief)
EVIDENCE = "evidence"  #: float [B,P+1]: what reaches the belief update: O if queried, else null
QUERY_FAILED = "query_failed"  #: bool [B]: a query on an empty cell ended the episode at this step
QUERY_COUNT = "query_count"  #: int64 [B]: queries so far this episode
EMPTY_QUERY_COUNT = "empty_query_count"  #: int64 [B]: queries on cells with no event so far
EMPTY_VISIT_COUNT = "empty_visit_count"  #: int64 [B]: move steps that ended on an empty cell (NEs)
UNCERTAIN_QUERY_COUNT = "uncertain_query_count"  #: int64 [B]: queries on an uncertain (ab) cell that reached the belief

# -- BeliefProgression ---------------------------------------------------------------------------
BELIEF_TOKENS = "belief_tokens"  #: int16 [B,K,N]: node token ids of the K formula graphs (0 = pad)
BELIEF_PARENTS = "belief_parents"  #: int16 [B,K,N]: parent node index (-1 for root and padding)
BELIEF_EDGE_TYPES = "belief_edge_types"  #: int8 [B,K,N]: type of the edge to the parent (arg/arg1/arg2)
BELIEF_WEIGHTS = "belief_weights"  #: float32 [B,K]: b(psi) of each support formula (0 on padding)
BELIEF_MASK = "belief_mask"  #: bool [B,K]: which of the K slots hold a formula
#: bool [B,K]: the slot that holds psi_truth (at most one; none where the support lacks it). Privileged: the
#: hidden truth, for a critic during training only (``model.privileged_critic``); no actor may read it
TRUTH_SLOT = "truth_slot"
SUCCESS = "success"  #: bool [B]: the episode ended with psi_truth = true
COMPLETED_UNCERTAIN = "completed_uncertain"  #: bool [B]: ended by a belief branch completing the uncertain disjunct
TRUTH_UNCERTAIN = "truth_uncertain"  #: bool [B]: the truth completed the uncertain disjunct (r~ paid)
PRUNED_MASS = "pruned_mass"  #: float32 [B]: belief mass dropped by the K cap this episode
COMPLETED_WEIGHT = "completed_weight"  #: float32 [B]: at the end, the belief of the branches that became true
#: int64 [B]: the index of the episode's task among its sampler's fixed tasks (``grid_subset_<n>``, ``fig4``, ...;
#: what a task priority counts by); -1 where the sampler draws from an open space (``grid``)
TASK_INDEX = "task_index"

REWARD = "reward"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
