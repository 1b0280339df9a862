# The recorder's statistics, published periodically (and saved as stats.json at the close).

# Bag directory and its .mcap files so far.
string bag
string[] files
# Seconds since the recorder started.
float64 elapsed_s
# True in the last statistics, once the bag is complete.
bool closed
RecordedTopic[] topics
